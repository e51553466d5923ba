"""Start and stop the course's JupyterHub: ``make hub`` (``python deploy/hub.py start``) and
``make hub-stop`` (``python deploy/hub.py stop``).

``start`` runs JupyterHub with deploy/jupyterhub_config.py in the background, its log in
``<state>/hub.log`` (state: ``SO3_HUB_STATE``, default deploy/run/), and returns when the hub
answers on its port (or stops it again and fails, with the end of the log). ``stop`` stops it
with SIGTERM: the hub then stops every server it started, the formgrader service and the
proxy; what still runs after 30 seconds is killed. Root only: PAM reads /etc/shadow and the
spawner starts each server as its user.

The students' servers run on the course's environment (this Python's virtual environment) and
read deploy/: both must be reachable by every account. Where the interpreter the environment
was built from lies in a folder other users cannot enter (a pyenv under /root), ``start``
refuses, unless ``SO3_HUB_SHOW_CLOSED=1``: then the hub runs in a private mount namespace of its
own where that folder is covered by an empty tmpfs and only the environment, its interpreter
and deploy/ are shown again at their paths (for a development machine; nothing else changes).
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

DEPLOY = Path(__file__).resolve().parent
STATE = Path(os.environ.get("SO3_HUB_STATE") or DEPLOY / "run")
PID = STATE / "hub.pid"
LOG = STATE / "hub.log"
PROXY = DEPLOY / "node_modules" / ".bin" / "configurable-http-proxy"
JUPYTERHUB = Path(sys.prefix) / "bin" / "jupyterhub"
STOP_SECONDS = 30


def closed_ancestor(path: Path) -> Path | None:
    """The outermost folder above ``path`` (or ``path`` itself) other users may not enter."""
    for folder in [*reversed(path.parents), path]:
        if not folder.stat().st_mode & stat.S_IXOTH:
            return folder
    return None


def shown_paths() -> list[Path]:
    """What every account's server must reach: the environment, its interpreter, deploy/."""
    return sorted({Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve(), DEPLOY})


def namespace(command: list[str], closed: dict[Path, Path], aside: Path) -> list[str]:
    """``command`` in a private mount namespace where each closed folder is an empty tmpfs
    (mode 0755) with the paths of ``closed`` bound back at their places (through ``aside``,
    an empty folder outside them)."""
    script, args = [], []
    for index, path in enumerate(closed):
        (aside / str(index)).mkdir(parents=True, exist_ok=True)
        n = 2 * index + 1
        script.append(f'mount --bind "${{{n}}}" "${{{n + 1}}}"')
        args += [str(path), str(aside / str(index))]
    for folder in sorted(set(closed.values())):
        script.append(f"mount -t tmpfs -o mode=0755 tmpfs {shlex.quote(str(folder))}")
    for index in range(len(closed)):
        n = 2 * index + 1
        script.append(f'mkdir -p "${{{n}}}" && mount --move "${{{n + 1}}}" "${{{n}}}"')
    body = " && ".join(script) + f' && shift {len(args)} && exec "$@"'
    return ["unshare", "--mount", "--propagation", "private", "sh", "-c", body, "sh", *args,
            *command]  # fmt: skip


def running() -> int | None:
    """The pid of the hub this state folder started, if it still runs."""
    try:
        pid = int(PID.read_text())
        os.kill(pid, 0)
    except (OSError, ValueError):
        return None
    return pid


def hub_url() -> str:
    ip = os.environ.get("SO3_HUB_IP", "127.0.0.1")
    return f"http://{ip}:{os.environ.get('SO3_HUB_PORT', '8000')}"


def answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url + "/hub/api", timeout=5) as reply:
            return reply.status == 200
    except (urllib.error.URLError, OSError):
        return False


def start() -> int:
    """Start the hub; 0 once it answers."""
    if os.geteuid() != 0:
        print("make hub runs as root (PAM and the local spawner need it)", file=sys.stderr)
        return 1
    if not os.environ.get("SO3_HUB_INSTRUCTORS"):
        print("set SO3_HUB_INSTRUCTORS to the instructors' accounts (a,b,...)", file=sys.stderr)
        return 1
    if not PROXY.is_file():
        print(f"no {PROXY}: run `npm ci` in {DEPLOY} (make hub does)", file=sys.stderr)
        return 1
    if running():
        print(f"a hub already runs (pid {running()}): make hub-stop first", file=sys.stderr)
        return 1
    url = hub_url()
    if answers(url):
        print(f"something already answers on {url}: set HUB_PORT", file=sys.stderr)
        return 1
    STATE.mkdir(parents=True, exist_ok=True)
    STATE.chmod(0o700)  # the cookie secret and the hub's database
    closed = {p: a for p in shown_paths() if (a := closed_ancestor(p)) is not None}
    command = [str(JUPYTERHUB), "-f", str(DEPLOY / "jupyterhub_config.py")]
    aside = None
    if closed:
        where = ", ".join(f"{p} (in {a})" for p, a in closed.items())
        if os.environ.get("SO3_HUB_SHOW_CLOSED") != "1":
            print(
                f"other accounts cannot reach {where}: build the course's .venv from an "
                "interpreter every account can read (e.g. make venv PYTHON=/usr/bin/python3.11) "
                "in a clone they can enter, or set SO3_HUB_SHOW_CLOSED=1",
                file=sys.stderr,
            )
            return 1
        aside = Path(tempfile.mkdtemp(prefix="so3-hub-"))  # outside every closed folder
        command = namespace(command, closed, aside)
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        # started where SIGINT is ignored (in the background of a script, under nohup): the hub
        # and the servers would inherit that and each stop only after the spawner's 10 s wait
        signal.signal(signal.SIGINT, signal.default_int_handler)  # children: the default
    with LOG.open("ab") as log:
        hub = subprocess.Popen(
            command, cwd=STATE, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
            start_new_session=True,
        )  # fmt: skip
    PID.write_text(f"{hub.pid}\n")
    try:
        return wait(hub, url)
    finally:
        if aside:  # the namespace is made at once; outside it the folder is empty
            shutil.rmtree(aside, ignore_errors=True)


def wait(hub: subprocess.Popen, url: str) -> int:
    """0 once the hub answers on ``url``; otherwise it is stopped and 1."""
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and hub.poll() is None:
        if answers(url):
            print(f"JupyterHub on {url} (pid {hub.pid}, log {LOG})")
            return 0
        time.sleep(0.5)
    print(f"the hub did not start; the end of {LOG}:", file=sys.stderr)
    print("\n".join(LOG.read_text(errors="replace").splitlines()[-30:]), file=sys.stderr)
    stop()
    return 1


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def stop() -> int:
    """Stop the hub (and so its servers, the formgrader and the proxy); 0 when none runs."""
    pid = running()
    if pid is None:
        print("no hub runs")
    else:
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_SECONDS
        while time.monotonic() < deadline and not gone(pid):
            time.sleep(0.2)
        if not gone(pid):
            print(f"the hub did not stop in {STOP_SECONDS} s: killed", file=sys.stderr)
            os.killpg(pid, signal.SIGKILL)
        print(f"hub stopped (pid {pid})")
    proxy = STATE / "proxy.pid"
    if proxy.is_file():  # left only by a hub that was killed
        try:
            os.kill(int(proxy.read_text()), signal.SIGTERM)
            print("proxy stopped")
        except (OSError, ValueError):
            pass
        proxy.unlink()
    PID.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    commands = {"start": start, "stop": stop}
    if len(sys.argv) != 2 or sys.argv[1] not in commands:
        sys.exit("usage: python deploy/hub.py start|stop")
    sys.exit(commands[sys.argv[1]]())
