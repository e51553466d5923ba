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
  - caption: Rigid-body motions
    chapters:
      - file: book/se3
      - file: book/se3-exponential
        sections:
          - file: notebooks/derivations/07-twist-exponential
      - file: book/so3-jacobians
        sections:
          - file: notebooks/derivations/09-jacobians-adjoint
      - file: book/se3-logarithm
        sections:
          - file: notebooks/derivations/08-se3-logarithm
      - file: book/se2
        sections:
          - file: notebooks/derivations/10-se2
  - caption: Calculus on the groups
    chapters:
      - file: book/calculus
        sections:
          - file: notebooks/derivations/11-se3-calculus
  - caption: Wrapping up
    chapters:
      - file: book/summary
      - file: book/exercises
      - file: book/lecture-notes
      - file: book/references
      - file: book/instructor-guide
      - file: book/deployment
