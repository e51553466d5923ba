# Table of contents of the course book (jupyter-book 1, format jb-book).
format: jb-book
root: book/intro
parts:
  - caption: The exponential map
    chapters:
      - file: book/matrix-exponential
      - file: book/lie-groups
      - file: book/imu-example
      - file: book/representations
  - caption: Rotations
    chapters:
      - file: book/so3
      - file: book/rodrigues
        sections:
          - file: notebooks/derivations/01-hat-map-and-lemma
          - file: notebooks/derivations/02-w-power-pattern
          - file: notebooks/derivations/03-rodrigues-from-series
          - file: notebooks/derivations/04-exp-is-a-rotation
          - file: notebooks/derivations/06-small-angle-series
      - file: book/logarithm
        sections:
          - file: notebooks/derivations/05-logarithm
  - caption: Wrapping up
    chapters:
      - file: book/summary
      - file: book/exercises
      - file: book/lecture-notes
      - file: book/references
      - file: book/instructor-guide
