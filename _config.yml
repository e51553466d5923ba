# Jupyter Book 1 configuration of the course book. Build with `make book`
# (jupyter-book build . -W -n --keep-going); the HTML goes to _build/html.
title: "The exponential map of rigid-body motion"
author: "Course authors"
copyright: "2026"
logo: ""
only_build_toc_files: true

exclude_patterns:
  - .venv
  - .venv/**
  - _build
  - "**/.ipynb_checkpoints"
  - grader
  - grader/**
  - solutions
  - solutions/**
  - notebooks/so3-exp-log
  - notebooks/so3-exp-log/**
  - notebooks/se3-exp-log
  - notebooks/se3-exp-log/**
  - notebooks/se3-jacobians
  - notebooks/se3-jacobians/**
  - tests
  - tests/**
  - bench
  - bench/**
  - .ci
  - .git
  - .pytest_cache
  - .ruff_cache
  - .hypothesis
  - README.md
  - book/README.md
  - book/_ext

execute:
  execute_notebooks: cache
  allow_errors: false
  timeout: 180
  stderr_output: show
  exclude_patterns:
    - notebooks/so3-exp-log/*
    - notebooks/se3-exp-log/*
    - notebooks/se3-jacobians/*

parse:
  myst_enable_extensions:
    - amsmath
    - dollarmath
    - colon_fence
    - deflist
    - substitution

bibtex_bibfiles:
  - book/references.bib

# One repository URL, set once: the launch buttons, the repository button and
# the "edit"/"issues" links all derive from it. Change it here when adopting the course.
repository:
  url: https://github.com/example-org/so3-exp-course
  branch: main

launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: https://mybinder.org
  jupyterhub_url: https://jupyterhub.example.org
  colab_url: https://colab.research.google.com
  thebe: false

html:
  use_repository_button: true
  use_issues_button: false
  use_edit_page_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  extra_footer: ""
  comments:
    hypothesis: false
    utterances: false

sphinx:
  local_extensions:
    book_assets: book/_ext
    cached_notebooks: book/_ext
    # the interactive 3-D figures: plotly.js served from _static, on their pages only
    figure3d: book/_ext
  extra_extensions:
    - sphinx_proof
    - sphinx_exercise
    - sphinx-mathjax-offline
  config:
    bibtex_reference_style: author_year
    nb_merge_streams: true
    html_context:
      default_mode: light
    html_favicon: book/_static/favicon.png
    # book/_static/book.css: the book's own styles (served with the book, like everything)
    html_static_path: [book/_static]
    html_css_files: [book.css]
    html_show_copyright: true
