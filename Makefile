# The course's commands. `make book` and `make test` are the two an instructor
# needs on a fresh clone; each sets up what it needs itself.

PYTHON     ?= python3.11
VENV       := .venv
PY         := $(VENV)/bin/python
STAMP      := $(VENV)/.requirements-installed
# Empty: every assignment under notebooks/ (a folder with a catalogue.toml).
ASSIGNMENT ?=
DEBS       := chromium bubblewrap python3-seccomp postgresql
JB_FLAGS   := -W -n --keep-going
# Two workers (the machines have 2 cores). Each test module is one xdist group (tests/conftest.py),
# so it stays on one worker and its module-scoped fixtures run once; the modules that read the
# shared batch (tests/batch.py) are one group, graded once. Groups are handed out in the order
# conftest.py sorts them (the longest first), not by their number of tests.
PYTEST_FLAGS ?= -n 2 --dist loadgroup --no-loadscope-reorder

.PHONY: help venv debs book book-clean test check lint release publish collect autograde feedback return-feedback grades report bench clean hub hub-stop

help:
	@echo "make book       build the HTML book into _build/html"
	@echo "make test       lint + the whole test suite (builds the book first)"
	@echo "make check      lint + the fast tests (not marked slow), for work in progress"
	@echo "make release    student version of every assignment (or ASSIGNMENT) into grader/release/"
	@echo "make publish    released assignment(s) into nbgrader's exchange (SO3_EXCHANGE)"
	@echo "make collect    the exchange's newest submissions into grader/submitted/"
	@echo "make autograde  grade the submissions under grader/submitted/ (JOBS=N, SHARD=K/N, REGRADE=1)"
	@echo "make feedback   feedback HTML per student under grader/feedback/"
	@echo "make return-feedback  that feedback into the exchange, for nbgrader fetch_feedback"
	@echo "make grades     grader/grades.csv and grader/grades-by-question.csv, then make report"
	@echo "make report     class report per assignment: grader/reports/class-<assignment>.html, .json"
	@echo "make bench      benchmarks; table in bench/RESULTS.md"
	@echo "make hub        as root: the course's JupyterHub (deploy/) on HUB_IP:HUB_PORT"
	@echo "make hub-stop   stop the hub and everything it started"

# The virtual environment, (re)built whenever requirements.txt changes.
$(STAMP): requirements.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .
	@touch $@

venv: $(STAMP)

# Debian packages the tests need: chromium (browser test), bubblewrap (grading sandbox),
# postgresql (the tests start throw-away servers of it; pg_dump backs a PostgreSQL gradebook up).
debs:
	@missing=""; for p in $(DEBS); do \
	  [ "$$(dpkg-query -W -f='$${Status}' $$p 2>/dev/null)" = "install ok installed" ] || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi

# The book's notebooks (pages and derivations) are executed two at a time into the execution
# cache (jupyter-cache's local-parallel executor: one kernel per core, each in its notebook's
# folder, as the build runs them), then the build takes every unchanged notebook from that cache
# (execute_notebooks: cache) and executes only what failed there, so that it reports the error.
# BOOK_OUT: where _build/ goes (jupyter-book's --path-output). The timeout is _config.yml's.
BOOK_OUT   ?= .
BOOK_CACHE := $(BOOK_OUT)/_build/.jupyter_cache
# They are added, and so executed, in this order, handed to the two workers one at a time
# (book/_ext/book_tool.py): the longest (BOOK_FIRST, by their execution seconds) go first and the
# rest follow by their number of code cells: the build does not end with a long notebook alone.
# A page without a code cell is left out (there is nothing to execute; book/_ext/cached_notebooks.py
# starts no kernel for it in the build either). A new page needs no entry here.
BOOK_FIRST := $(addprefix notebooks/derivations/,11-se3-calculus.md 03-rodrigues-from-series.md \
  07-twist-exponential.md 05-logarithm.md) book/logarithm.md book/imu-example.md \
  $(addprefix notebooks/derivations/,08-se3-logarithm.md 09-jacobians-adjoint.md) \
  book/lie-groups.md book/exercises.md
BOOK_REST := $(filter-out $(BOOK_FIRST) %/README.md,$(wildcard book/*.md notebooks/derivations/*.md))
BOOK_NOTEBOOKS := $(wildcard $(BOOK_FIRST)) $(shell grep -c '^```{code-cell}' $(BOOK_REST) | grep -v ':0$$' | sort -t: -k2,2nr -s | cut -d: -f1)

# jcache and jupyter-book run through book/_ext/book_tool.py: without compiling the grammars of
# rfc3987-syntax at import (seconds per process, for two string formats nothing here checks), and
# with the executor's pool handing out one notebook at a time (in the order above). With
# ONE_BLAS_THREAD the kernels (two at a time, one per core) run OpenBLAS on one thread: with its
# default thread pool each small matrix product (SciPy's expm of a 4 x 4 matrix, ...) wakes
# threads that compete with the other kernel (or test worker), tens of times slower on a busy
# machine. The tests run with it too; the grading sandbox sets it for its kernels itself.
ONE_BLAS_THREAD := OPENBLAS_NUM_THREADS=1
BOOK_RUN := $(ONE_BLAS_THREAD) $(PY) book/_ext/book_tool.py

book: $(STAMP)
	@mkdir -p $(BOOK_CACHE)
	$(BOOK_RUN) $(VENV)/bin/jcache notebook --cache-path $(BOOK_CACHE) add --reader myst_nb_md \
	  $(BOOK_NOTEBOOKS) >/dev/null
	-$(BOOK_RUN) $(VENV)/bin/jcache project --cache-path $(BOOK_CACHE) execute \
	  --executor local-parallel --timeout 180 --verbosity WARNING
	$(BOOK_RUN) $(VENV)/bin/jupyter-book build . --path-output $(BOOK_OUT) $(JB_FLAGS)

book-clean:
	rm -rf _build

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check solutions tests grader bench

test: $(STAMP) debs lint book
	$(ONE_BLAS_THREAD) $(PY) -m pytest $(PYTEST_FLAGS)

# The fast tier: lint and the tests not marked slow (no book build, no sandboxed kernel).
check: $(STAMP) lint
	$(ONE_BLAS_THREAD) $(PY) -m pytest -m "not slow" $(PYTEST_FLAGS)

release: $(STAMP)
	$(PY) -m grader.course release $(ASSIGNMENT)

# nbgrader's exchange (JupyterHub): root from SO3_EXCHANGE (default /srv/nbgrader/exchange).
publish: $(STAMP)
	$(PY) -m grader.course publish $(ASSIGNMENT)

collect: $(STAMP)
	$(PY) -m grader.course collect $(ASSIGNMENT)

return-feedback: $(STAMP)
	$(PY) -m grader.course return-feedback $(ASSIGNMENT)

# JOBS=N submissions at a time (default: the cores), SHARD=K/N this machine's share,
# REGRADE=1 grades again what is already graded as submitted.
autograde: $(STAMP) debs
	$(PY) -m grader.course autograde $(ASSIGNMENT) $(if $(JOBS),--jobs $(JOBS)) \
	  $(if $(SHARD),--shard $(SHARD)) $(if $(REGRADE),--regrade)

feedback: $(STAMP)
	$(PY) -m grader.course feedback $(ASSIGNMENT)

# grades ends with the class reports (course.py grades writes them too).
grades: $(STAMP)
	$(PY) -m grader.course grades $(ASSIGNMENT)

report: $(STAMP)
	$(PY) -m grader.course report $(ASSIGNMENT)

bench: $(STAMP)
	$(PY) -m bench.run

clean: book-clean
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis tests/artifacts

# The course's JupyterHub (deploy/, book/deployment.md "Running the course on JupyterHub"), as
# root: HUB_IP and HUB_PORT where it listens; SO3_HUB_INSTRUCTORS (required), SO3_HUB_STUDENTS,
# SO3_COURSE_ROOT, SO3_EXCHANGE from the environment (deploy/jupyterhub_config.py). The proxy,
# configurable-http-proxy, comes pinned from deploy/package-lock.json by npm ci.
HUB_IP   ?= 127.0.0.1
HUB_PORT ?= 8000

deploy/node_modules/.package-lock.json: deploy/package-lock.json
	cd deploy && npm ci --no-audit --no-fund

hub: $(STAMP) deploy/node_modules/.package-lock.json
	SO3_HUB_IP=$(HUB_IP) SO3_HUB_PORT=$(HUB_PORT) $(PY) deploy/hub.py start

# Stops the hub, and with it every server it started, the formgrader and the proxy.
hub-stop:
	$(PY) deploy/hub.py stop
