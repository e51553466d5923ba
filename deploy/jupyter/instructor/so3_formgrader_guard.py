"""A Jupyter server extension of the instructor's servers and of the formgrader service: the
formgrader's *autograde* button refuses to grade and says to run ``make autograde``; its
feedback buttons refuse and say to run ``make feedback`` and ``make return-feedback``.

nbgrader's button (``POST /formgrader/api/submission/<assignment>/<student>/autograde``) runs
nbgrader's autograder inside the formgrader's server process, straight into the course's
autograded folder and gradebook. It would load the course's configuration (the sandbox
included), but not the course's grading engine (grader/autograde.py): no private staging
folder and gradebook per submission, no single transaction, no commit marker. Before it runs a
cell it removes the submission's autograded folder, so one click would also take away a grade
`make autograde` recorded. The route is answered here instead, before nbgrader's handler sees
it, in the JSON nbgrader's page reads (``success``, ``log``, ``error``; the page shows the
log); nothing is graded, copied or removed.

The feedback buttons (*generate feedback* and *release feedback*, of an assignment or of one
student) refuse the same way: nbgrader's would write the pages without the copy of MathJax
beside them and without the lateness, and release them into the exchange as they are, where
the students' math would not render; ``make feedback`` and ``make return-feedback`` do both.
"""

from __future__ import annotations

import json

from jupyter_server.base.handlers import JupyterHandler
from jupyter_server.serverapp import ServerApp
from tornado import web
from tornado.routing import HostMatches, Rule
from tornado.web import _ApplicationRouter

ROUTE = r"/formgrader/api/submission/([^/]+)/([^/]+)/autograde"
FEEDBACK_ROUTES = (
    r"/formgrader/api/assignment/([^/]+)/(generate_feedback|release_feedback)",
    r"/formgrader/api/assignment/([^/]+)/[^/]+/(generate_feedback|release_feedback)",
)
REFUSAL = (
    "The formgrader does not grade this course.\n"
    "Grade in the course folder with `make autograde ASSIGNMENT={assignment}`:\n"
    "it runs every submission in the sandbox and records each grade in one\n"
    "transaction; the formgrader then shows the grades."
)
FEEDBACK_REFUSAL = (
    "The formgrader does not write this course's feedback.\n"
    "In the course folder, run `make feedback ASSIGNMENT={assignment}`, then\n"
    "`make return-feedback ASSIGNMENT={assignment}`: their pages carry the\n"
    "course's summary and MathJax, so that the students' math renders offline."
)


def _refused(handler: JupyterHandler, message: str) -> None:
    # a JSON text as nbgrader's own handlers write it (its page parses the text itself)
    handler.finish(json.dumps({"success": False, "log": message, "error": ""}))


class RefuseAutograde(JupyterHandler):
    """The autograde button's request: refused, with what to run instead."""

    @web.authenticated
    def post(self, assignment: str, student: str) -> None:
        self.log.warning("formgrader autograde of %s for %s refused", assignment, student)
        _refused(self, REFUSAL.format(assignment=assignment))


class RefuseFeedback(JupyterHandler):
    """A feedback button's request (generate or release, all or one): refused, with what to
    run instead."""

    @web.authenticated
    def post(self, assignment: str, action: str) -> None:
        self.log.warning("formgrader %s of %s refused", action, assignment)
        _refused(self, FEEDBACK_REFUSAL.format(assignment=assignment))


def _jupyter_server_extension_points() -> list[dict]:
    return [{"module": "so3_formgrader_guard"}]


def _load_jupyter_server_extension(serverapp: ServerApp) -> None:
    """Put the refusal in front of every other route (tornado takes the first rule that
    matches; nbgrader's formgrader adds its own routes after the server's)."""
    app = serverapp.web_app
    base = app.settings["base_url"].rstrip("/")
    rules = [(base + ROUTE, RefuseAutograde)]
    rules += [(base + route, RefuseFeedback) for route in FEEDBACK_ROUTES]
    router = _ApplicationRouter(app, rules)
    app.default_router.rules.insert(0, Rule(HostMatches(".*$"), router))
    serverapp.log.info(
        "so3_formgrader_guard: the formgrader's autograde and feedback buttons refuse"
    )
