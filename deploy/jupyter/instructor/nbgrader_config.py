"""nbgrader configuration of the instructor's servers and of the formgrader service: the
course's own configuration, grader/nbgrader_config.py of the instructor's clone (SO3_COURSE_ROOT,
set by deploy/jupyterhub_config.py), as `make release` and the other commands read it."""

import os
from pathlib import Path

c = get_config()  # noqa: F821 (provided by traitlets when it loads this file)
COURSE = Path(os.environ.get("SO3_COURSE_ROOT", "")).expanduser()
if not (COURSE / "grader" / "nbgrader_config.py").is_file():
    raise RuntimeError(f"SO3_COURSE_ROOT={str(COURSE)!r} is not a clone of the course")
load_subconfig(str(COURSE / "grader" / "nbgrader_config.py"))  # noqa: F821 (traitlets)
