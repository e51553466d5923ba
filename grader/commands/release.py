"""``course.py release [assignment]``: the student version into grader/release/<assignment>/.

nbgrader's ``generate_assignment``, after checking that the notebook's graded cells (grade ids,
points, report calls) agree with the catalogue, that the generators make usable inputs and that
``grading.py`` is the course's test helpers; the assignment and its grade cells go into the
gradebook.
"""

from __future__ import annotations

import sys

from grader.catalogue import CatalogueError
from grader.course import GRADER, Course


def run(course: Course, assignment: str) -> int:
    """Student version into the release folder; the assignment is put in the gradebook."""
    import nbformat

    source = course.folder("source") / assignment
    if not source.is_dir():
        print(f"no source folder {source}", file=sys.stderr)
        return 1
    try:
        catalogue = course.assignment(assignment)
        notebook = nbformat.read(source / f"{catalogue.notebook}.ipynb", as_version=4)
        catalogue.check_inputs()
    except (CatalogueError, OSError) as error:
        print(f"release of {assignment} failed: {error}", file=sys.stderr)
        return 1
    mismatches = catalogue.mismatches(notebook)
    helpers = source / "grading.py"
    engine = GRADER / "kernel" / "grading.py"
    if not helpers.is_file() or helpers.read_bytes() != engine.read_bytes():
        mismatches.append(
            f"{helpers} must be the course's test helpers, a link to {engine} "
            "(ln -s ../../grader/kernel/grading.py grading.py in the assignment folder)"
        )
    if mismatches:
        print(f"release of {assignment} failed (the notebook, catalogue.toml, grading.py):",
              *mismatches, sep="\n  ", file=sys.stderr)  # fmt: skip
        return 1
    result = course.api.generate_assignment(assignment, force=True, create=True)
    if not result["success"]:
        print(result.get("log", ""), result.get("error", ""), sep="\n", file=sys.stderr)
        print(f"release of {assignment} failed", file=sys.stderr)
        return 1
    with course.gradebook() as gb:
        points = gb.find_assignment(assignment).max_score
    out = course.folder("release") / assignment
    print(f"released {assignment} ({points:g} points) into {out.relative_to(course.root)}")
    return 0
