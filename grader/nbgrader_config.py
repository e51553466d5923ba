"""nbgrader configuration of the course (instructors only).

Read by ``grader/course.py`` (and by the ``nbgrader`` command line run from ``grader/``). The
course root is the repository root, so paths below are relative to it. Environment variables:

- ``SO3_GRADEBOOK_URL``: SQLAlchemy URL of the gradebook (default: SQLite file
  ``grader/gradebook.db``), e.g. ``postgresql://user@host/so3`` for PostgreSQL (driver
  psycopg 3; see README.md, "The gradebook on PostgreSQL").
- ``SO3_KERNEL_NAME``: Jupyter kernel that runs the submissions while grading (default: the
  kernel named in the source notebook, ``python3``). A sandboxed kernel is plugged in here, or by
  setting ``Execute.kernel_manager_class`` / ``KernelManager`` options below.
- ``SO3_CELL_TIMEOUT``: seconds (on the clock) one cell may run while grading (default 60).
- ``SO3_OUTPUT_TIMEOUT``: seconds (on the clock) the grader waits, after a cell's reply, for
  the last outputs of the cell (default 30); a kernel that sends none in that time (one that
  caught the interrupt of a cell time-out) is unresponsive and the later cells score 0.
- ``SO3_CALL_TIME_LIMIT``: seconds of CPU time one call of a student function may take in the
  test cells (default 2; waiting included, ten times as long on the clock): the kernel reads
  it (``CALL_TIME_LIMIT`` of ``grader/kernel/grading.py``), the sandbox passes it on.
- The sandbox's own limits (the kernel's CPU time, memory, processes, scratch, wall clock:
  ``GRADER_SANDBOX_CPU_SECONDS``, ``GRADER_SANDBOX_WALL_SECONDS``...) are read by
  ``sandbox/launch.py``, whose docstring lists them with their defaults.
- ``SO3_SANDBOX``: every submission runs in the sandboxed kernel of ``sandbox/`` unless this is
  ``0`` (for debugging only: then student code runs with the grader's rights).
- ``SO3_MAX_OUTPUT``: characters of output kept per cell while grading (default 100000).
- ``SO3_EXCHANGE``: root of nbgrader's exchange, the folder shared with the students on a
  JupyterHub (default ``/srv/nbgrader/exchange``, nbgrader's own default).
- ``SO3_COURSE_ID``: nbgrader's course id, the name of the course in the exchange and the
  gradebook (default ``rigid-body-motion``); the students' nbgrader must be given the same.
"""

import os
from pathlib import Path

from nbconvert.preprocessors import ClearMetadataPreprocessor, CSSHTMLHeaderPreprocessor
from nbgrader.converters import GenerateAssignment
from nbgrader.preprocessors import (
    AssignLatePenalties,
    CheckCellMetadata,
    ClearOutput,
    DeduplicateIds,
    GetGrades,
    IgnorePattern,
    LimitOutput,
    OverwriteCells,
    OverwriteKernelspec,
    SaveAutoGrades,
)

c = get_config()  # noqa: F821 (provided by traitlets when it loads this file)

GRADER = Path(__file__).resolve().parent
ROOT = GRADER.parent

from grader.preprocessors import (  # noqa: E402 (after get_config, as traitlets loads this file)
    CheckCellMetadataOnce,
    ClearHiddenTestsOfTestCells,
    CompareResults,
    FeedbackOutputs,
    FeedbackSummary,
    ProvideInputs,
    RestoreCells,
    SafeExecute,
)

c.CourseDirectory.root = str(ROOT)
c.CourseDirectory.course_id = os.environ.get("SO3_COURSE_ID", "rigid-body-motion")
c.CourseDirectory.source_directory = "notebooks"
c.CourseDirectory.release_directory = "grader/release"
c.CourseDirectory.submitted_directory = "grader/submitted"
c.CourseDirectory.autograded_directory = "grader/autograded"
c.CourseDirectory.feedback_directory = "grader/feedback"
c.CourseDirectory.solution_directory = "grader/solution"
# nbgrader's exchange (JupyterHub): `course.py publish` releases into it, students fetch and
# submit with nbgrader, `course.py collect` brings the submissions into submitted_directory and
# `course.py return-feedback` puts the feedback there. Students' nbgrader needs the same root and
# course id (in their nbgrader_config.py, e.g. /etc/jupyter/nbgrader_config.py). Publishing
# again replaces the student version in the exchange (those who fetched it keep their copy).
c.Exchange.root = os.environ.get("SO3_EXCHANGE", "/srv/nbgrader/exchange")
c.ExchangeReleaseAssignment.force = True
c.CourseDirectory.db_url = os.environ.get(
    "SO3_GRADEBOOK_URL", "sqlite:///" + str(GRADER / "gradebook.db")
)
# An assignment folder (notebooks/<assignment>/) holds its notebook, the test helpers
# grading.py (released beside it), its catalogue of graded tests, their input generators and
# its known mistakes (mistakes.toml, which the tests read). The catalogue, the generators and
# the mistakes stay with the instructor: they are not released, and not copied into the
# folders the submissions run in.
c.CourseDirectory.ignore = [
    ".ipynb_checkpoints",
    "*.pyc",
    "__pycache__",
    "feedback",
    "*.md",
    "catalogue.toml",
    "generators.py",
    "mistakes.toml",
    # autograde's commit marker (grader/autograde.py): not copied into feedback, and one a
    # student submits is replaced by the grader's own
    ".grading-run.json",
]

# Grading limits (grader/README.md, "Limits", says why each is what it is). A cell that runs
# longer than this on the clock is interrupted (it scores 0, the rest of the notebook still
# runs): a backstop, far above what an honest cell takes on a busy machine. What stands for
# "too much computation" is CPU time, the same on a busy machine as on an idle one: each call
# of a student function inside the test cells (CALL_TIME_LIMIT of the grading helpers) and the
# kernel as a whole (the sandbox's RLIMIT_CPU).
# Each limit is a setting (the module's docstring): the tests set them small, so that a hostile
# submission costs them seconds, not minutes.


def _seconds(name: str, default: str) -> int:
    """A positive whole number of seconds from the environment variable ``name``."""
    raw = os.environ.get(name) or default
    if not raw.strip().isdigit() or int(raw) <= 0:
        raise ValueError(f"{name} must be a positive whole number of seconds, got {raw!r}")
    return int(raw)


c.Execute.timeout = _seconds("SO3_CELL_TIMEOUT", "60")
c.Execute.interrupt_on_timeout = True
c.Execute.startup_timeout = 120
# After a cell's reply, how long its last outputs may take to arrive (nbclient's default, 4 s,
# is short enough for a busy machine to miss; nbgrader then treats the kernel as unresponsive).
c.Execute.iopub_timeout = _seconds("SO3_OUTPUT_TIMEOUT", "30")
# The CPU time per call of a student function is read in the kernel (grader/kernel/grading.py,
# from the environment the kernel inherits; the sandbox passes it on): checked here, so that a
# wrong value stops the command before any kernel starts.
if os.environ.get("SO3_CALL_TIME_LIMIT"):
    from grader.kernel.grading import CALL_TIME_DEFAULT, CALL_TIME_SETTING, seconds_from_env

    seconds_from_env(CALL_TIME_SETTING, CALL_TIME_DEFAULT)
if os.environ.get("SO3_KERNEL_NAME"):
    c.Execute.kernel_name = os.environ["SO3_KERNEL_NAME"]

# Broken and hostile submissions (see preprocessors.py): before grading, missing released cells are
# put back and known cells get their released metadata (RestoreCells), then nbgrader restores
# the instructor's source of every locked cell from the gradebook (OverwriteCells). Execution
# never credits a cell after the kernel died and keeps at most SO3_MAX_OUTPUT characters of
# output per cell (SafeExecute), then at most 1000 lines (nbgrader's LimitOutput). The graded
# cells only send the student's results on the inputs ProvideInputs made from the catalogue;
# CompareResults judges them here, in the grading process, against the reference solutions/
# (the expected values never enter the kernel).
c.Autograde.sanitize_preprocessors = [
    ClearOutput,
    DeduplicateIds,
    OverwriteKernelspec,
    RestoreCells,
    OverwriteCells,
    CheckCellMetadataOnce,
]
c.Autograde.autograde_preprocessors = [
    ProvideInputs,
    SafeExecute,
    CompareResults,
    IgnorePattern,
    ClearMetadataPreprocessor,
    LimitOutput,
    SaveAutoGrades,
    AssignLatePenalties,
    CheckCellMetadataOnce,
]
# nbgrader's own release steps, its metadata check among them with the schema checked once
c.GenerateAssignment.preprocessors = [
    CheckCellMetadataOnce if step is CheckCellMetadata else step
    for step in GenerateAssignment.class_traits()["preprocessors"].default()
]
c.RestoreCells.release_directory = str(ROOT / "grader" / "release")
# The catalogues are read from the assignment folders; what grading found (verdicts, faults) is
# recorded per submitted notebook under grader/reports/records/ (see records.record_path).
for name in ("ProvideInputs", "CompareResults"):
    c[name].source_directory = str(ROOT / "notebooks")
RECORDS = GRADER / "reports" / "records"
c.CompareResults.record_directory = str(RECORDS)
c.FeedbackOutputs.record_directory = str(RECORDS)
MAX_OUTPUT = int(os.environ.get("SO3_MAX_OUTPUT", "100000"))
c.SafeExecute.max_output_bytes = MAX_OUTPUT
c.LimitOutput.max_lines = 1000
# The sandboxed kernel itself drops what a cell prints beyond 10 times that, before it is sent
# (grader/sandbox/kernel_startup.py): printing a lot then costs little time, and the grading
# process still sees more than its own cap, so it cuts and reports exactly as before.
os.environ["GRADER_SANDBOX_OUTPUT_CHARS"] = str(10 * MAX_OUTPUT)

# Feedback shows the student's code and the messages of the tests, never the hidden tests
# (nbgrader's default feedback keeps them): strip them before the HTML is written.
# Outputs are cut to what the grader wrote (FeedbackOutputs): a submission's own prints could
# quote the hidden tests, which run in its kernel.
c.GenerateFeedback.preprocessors = [
    ClearHiddenTestsOfTestCells,
    FeedbackOutputs,
    GetGrades,
    FeedbackSummary,
    CSSHTMLHeaderPreprocessor,
]
# The page: nbgrader's feedback template extended (grader/templates/course_feedback.html.j2):
# a summary from the verdicts at the top (FeedbackSummary) instead of nbgrader's list of test
# cells, no read-only code cells, MathJax from the copy next to the page (course.py feedback)
# instead of a CDN. SO3_BOOK_URL: where students read the book (the hints link to its chapters).
c.HTMLExporter.template_file = str(GRADER / "templates" / "course_feedback.html.j2")
c.FeedbackSummary.record_directory = str(RECORDS)

# The grading sandbox (grader/sandbox/, see its README): every submission runs in the sandboxed
# kernel (no network, no view of the course folders, resource limits). SO3_SANDBOX=0 switches it
# off, for debugging only.
SANDBOX_CONFIG = GRADER / "sandbox" / "nbgrader_config.py"
if os.environ.get("SO3_SANDBOX", "1") != "0":
    load_subconfig(str(SANDBOX_CONFIG))  # noqa: F821 (provided by traitlets)
