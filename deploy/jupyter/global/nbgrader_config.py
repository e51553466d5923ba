"""nbgrader configuration of every account on the hub (what /etc/jupyter/nbgrader_config.py
holds on a hub without deploy/): the exchange root and the course id, the same as the
instructor's commands use (grader/nbgrader_config.py reads the same two variables). The hub
passes SO3_EXCHANGE and SO3_COURSE_ID to every server (deploy/jupyterhub_config.py)."""

import os

c = get_config()  # noqa: F821 (provided by traitlets when it loads this file)
c.Exchange.root = os.environ.get("SO3_EXCHANGE", "/srv/nbgrader/exchange")
c.CourseDirectory.course_id = os.environ.get("SO3_COURSE_ID", "rigid-body-motion")
