"""JupyterHub configuration of the course (``make hub`` starts it; book/deployment.md).

Real parts only: PAM against the machine's Unix accounts, the local process spawner (each
user's JupyterLab runs as that user, in its home), configurable-http-proxy from deploy/'s npm
lock, the course's Python environment (the clone's ``.venv``) for every server, nbgrader's
extensions per role, and the formgrader as the hub service nbgrader's documentation describes:
a notebook server named after the course id, run as the instructor, open to the hub group
``formgrade-<course id>``. Settings (environment variables; ``make hub`` passes its own):

- ``SO3_HUB_IP`` (default 127.0.0.1), ``SO3_HUB_PORT`` (default 8000): where the hub listens;
  the hub's own API, the proxy's API and the formgrader use the next three ports.
- ``SO3_HUB_STUDENTS``: the Unix group whose members may log in as students (default
  ``so3-students``).
- ``SO3_HUB_INSTRUCTORS``: the instructors' accounts, comma-separated; the first one runs the
  formgrader service, whose folder is the course.
- ``SO3_COURSE_ROOT``: the instructor's clone of the course, inside that account's home
  (default: the clone this file lies in).
- ``SO3_EXCHANGE``, ``SO3_COURSE_ID``: nbgrader's exchange root and course id, given to every
  server (deploy/jupyter/global/nbgrader_config.py reads them).
- ``SO3_HUB_STATE``: the hub's database, cookie secret and pid files (default deploy/run/).
"""

import os
import pwd
import sys
from pathlib import Path

c = get_config()  # noqa: F821 (provided by traitlets when it loads this file)

DEPLOY = Path(__file__).resolve().parent
CLONE = DEPLOY.parent
# The course's Python environment: the one this hub runs on (the clone's .venv).
ENV_BIN = Path(sys.prefix) / "bin"
JUPYTER = DEPLOY / "jupyter"  # the Jupyter configuration per role
STATE = Path(os.environ.get("SO3_HUB_STATE") or DEPLOY / "run")
IP = os.environ.get("SO3_HUB_IP", "127.0.0.1")
PORT = int(os.environ.get("SO3_HUB_PORT", "8000"))
COURSE_ID = os.environ.get("SO3_COURSE_ID", "rigid-body-motion")
EXCHANGE = os.environ.get("SO3_EXCHANGE", "/srv/nbgrader/exchange")
COURSE = Path(os.environ.get("SO3_COURSE_ROOT") or CLONE)
STUDENTS = os.environ.get("SO3_HUB_STUDENTS", "so3-students")
INSTRUCTORS = [n for n in os.environ.get("SO3_HUB_INSTRUCTORS", "").split(",") if n]
if not INSTRUCTORS:
    raise ValueError("SO3_HUB_INSTRUCTORS must name the instructors' accounts (a,b,...)")
for name in INSTRUCTORS:
    pwd.getpwnam(name)  # a KeyError names an account that does not exist

c.JupyterHub.ip = IP
c.JupyterHub.port = PORT
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = PORT + 1
c.ConfigurableHTTPProxy.api_url = f"http://127.0.0.1:{PORT + 2}"
c.ConfigurableHTTPProxy.command = [
    str(DEPLOY / "node_modules" / ".bin" / "configurable-http-proxy")
]
c.ConfigurableHTTPProxy.pid_file = str(STATE / "proxy.pid")
c.JupyterHub.db_url = "sqlite:///" + str(STATE / "jupyterhub.sqlite")
c.JupyterHub.cookie_secret_file = str(STATE / "jupyterhub_cookie_secret")
# Stopping the hub stops every server and the proxy (make hub-stop).
c.JupyterHub.cleanup_servers = True
c.JupyterHub.cleanup_proxy = True

# Log in with the Unix password; students by their group, instructors by name.
c.JupyterHub.authenticator_class = "pam"
c.PAMAuthenticator.open_sessions = False
c.Authenticator.allowed_users = set(INSTRUCTORS)
c.LocalAuthenticator.allowed_groups = {STUDENTS}
c.LocalAuthenticator.create_system_users = False

# Each server: JupyterLab of the course's environment, as the user, in its home.
c.JupyterHub.spawner_class = "localprocess"
c.Spawner.cmd = [str(ENV_BIN / "jupyterhub-singleuser")]
c.Spawner.default_url = "/lab"
c.Spawner.notebook_dir = "~"
c.Spawner.start_timeout = 90
c.Spawner.http_timeout = 90


def role_config(name: str) -> str:
    """JUPYTER_CONFIG_PATH of a user's server: its role's folder, then the global one."""
    role = "instructor" if name in INSTRUCTORS else "student"
    return os.pathsep.join([str(JUPYTER / role), str(JUPYTER / "global")])


COMMON = {
    "PATH": os.pathsep.join([str(ENV_BIN), "/usr/bin", "/bin"]),
    "SO3_EXCHANGE": EXCHANGE,
    "SO3_COURSE_ID": COURSE_ID,
}
INSTRUCTOR_ENV = {
    "SO3_COURSE_ROOT": str(COURSE),
    # the course's grader package and the formgrader's guard (so3_formgrader_guard)
    "PYTHONPATH": os.pathsep.join([str(COURSE), str(JUPYTER / "instructor")]),
}


def pre_spawn(spawner) -> None:
    """The server's environment: the course's settings, its role's Jupyter configuration and,
    for an instructor, the course folder."""
    env = {**COMMON, "JUPYTER_CONFIG_PATH": role_config(spawner.user.name)}
    if spawner.user.name in INSTRUCTORS:
        env.update(INSTRUCTOR_ENV)
    spawner.environment = env


c.Spawner.pre_spawn_hook = pre_spawn

# The formgrader: nbgrader's documented hub service, named after the course id, run as the
# (first) instructor in the course's parent folder, open to the group formgrade-<course id>.
FORMGRADE = f"formgrade-{COURSE_ID}"
c.JupyterHub.load_groups = {FORMGRADE: {"users": INSTRUCTORS}}
c.JupyterHub.load_roles = [
    {
        "name": FORMGRADE,
        "groups": [FORMGRADE],
        "scopes": [f"access:services!service={COURSE_ID}"],
    }
]
c.JupyterHub.services = [
    {
        "name": COURSE_ID,
        "url": f"http://127.0.0.1:{PORT + 3}",
        "command": [str(ENV_BIN / "jupyterhub-singleuser")],
        "user": INSTRUCTORS[0],
        "cwd": str(COURSE.parent),
        "oauth_no_confirm": True,
        "timeout": 90,  # as a server's start_timeout: the hub waits for it before it answers
        "environment": {
            **COMMON,
            **INSTRUCTOR_ENV,
            "JUPYTER_CONFIG_PATH": role_config(INSTRUCTORS[0]),
            "JUPYTERHUB_DEFAULT_URL": "/formgrader",
        },
    }
]
