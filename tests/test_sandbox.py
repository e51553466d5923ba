"""The grading sandbox (grader/sandbox/): real kernels started through nbclient with the kernel
spec ``grader-sandbox`` and the ipc transport, configured exactly as nbgrader is configured by
grader/sandbox/nbgrader_config.py. Requires bubblewrap (`make debs`)."""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import json
import os
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError
from traitlets.config import Config
from traitlets.config.loader import PyFileConfigLoader

from tests.course_copy import copy_course, wait_until
from tests.unprivileged import PYTHON, as_user

REPO = Path(__file__).resolve().parents[1]
SANDBOX = REPO / "grader" / "sandbox"
CONFIG_FILE = SANDBOX / "nbgrader_config.py"
LAUNCHER = SANDBOX / "launch.py"
KERNEL_NAME = "grader-sandbox"


@pytest.fixture(scope="module")
def sandbox_config() -> Iterator[Config]:
    """The traitlets config that nbgrader gets; fails (never skips) without bubblewrap."""
    if shutil.which("bwrap") is None:
        pytest.fail("bubblewrap (`bwrap`) is not installed: run `make debs`")
    saved = os.environ.get("JUPYTER_PATH")
    config = PyFileConfigLoader(str(CONFIG_FILE)).load_config()
    yield config
    if saved is None:
        os.environ.pop("JUPYTER_PATH", None)
    else:
        os.environ["JUPYTER_PATH"] = saved


class Kernel:
    """One sandboxed kernel driven by nbclient; ``run`` executes one cell."""

    def __init__(self, config: Config, workdir: Path, timeout: int = 60) -> None:
        self.nb = nbformat.v4.new_notebook()
        self.client = NotebookClient(
            self.nb,
            config=config,
            timeout=timeout,
            iopub_timeout=30,  # as grader/nbgrader_config.py: a busy machine delays outputs
            allow_errors=True,
            resources={"metadata": {"path": str(workdir)}},
        )
        self.first: tuple[str, str | None] | None = None  # what its first cell gave, if kept

    @property
    def launcher(self) -> subprocess.Popen:
        """The process jupyter_client started on the host (launch.py)."""
        return self.client.km.provisioner.process

    def cell(self, code: str) -> nbformat.NotebookNode:
        """Execute ``code`` as the next cell; return the cell with its outputs."""
        cell = nbformat.v4.new_code_cell(code)
        self.nb.cells.append(cell)
        self.client.execute_cell(cell, len(self.nb.cells) - 1)
        return cell

    def run(self, code: str) -> tuple[str, str | None]:
        """Execute ``code``; return (stdout text, name of the exception raised or None)."""
        cell = self.cell(code)
        stdout = "".join(
            o.text for o in cell.outputs if o.output_type == "stream" and o.name == "stdout"
        )
        errors = [o.ename for o in cell.outputs if o.output_type == "error"]
        return stdout, errors[0] if errors else None


def host_pids(marker: str) -> list[int]:
    """Host pids of the processes whose command line contains ``marker``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if marker.encode() in cmdline:
                pids.append(int(entry.name))
    return pids


def kernel_host_pid(kernel: Kernel) -> int:
    """Host pid of the ipykernel process of ``kernel`` (found by its connection file name)."""
    name = Path(kernel.client.km.connection_file).name.encode()
    pids = [
        pid
        for pid in host_pids("ipykernel_launcher")
        if _cmdline(pid).split(b"\0")[1:3] == [b"-m", b"ipykernel_launcher"]
        and name in _cmdline(pid)
    ]
    assert len(pids) == 1, pids
    return pids[0]


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def pids_in_namespace_of(pid: int) -> list[int]:
    """Host pids that share the pid namespace of ``pid``."""
    target = os.readlink(f"/proc/{pid}/ns/pid")
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if os.readlink(entry / "ns" / "pid") == target:
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def host_ip() -> str | None:
    """A non-loopback address of this machine, if it has one."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.254", 9))
        except OSError:
            return None
        address = probe.getsockname()[0]
    return None if address.startswith("127.") else address


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A submission folder: the kernel gets a scratch copy of it."""
    folder = tmp_path_factory.mktemp("submission") / "alice" / "so3-exp-log"
    folder.mkdir(parents=True)
    (folder / "data.txt").write_text("submitted\n")
    # the course's test helpers, as nbgrader copies them beside the notebook
    shutil.copy(REPO / "grader" / "kernel" / "grading.py", folder / "grading.py")
    # the notebook being graded, which imports SymPy (the startup file imports it at once)
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import sympy as sp")])
    nbformat.write(notebook, folder / "so3_exp_log.ipynb")
    return folder


@pytest.fixture(scope="module")
def kernel(sandbox_config: Config, workdir: Path) -> Iterator[Kernel]:
    """One sandboxed kernel shared by the tests that do not kill it; its first cell is
    ``NAMESPACE_PROBE`` (what it printed is ``first``)."""
    session = Kernel(sandbox_config, workdir)
    with session.client.setup_kernel():
        session.first = session.run(NAMESPACE_PROBE)
        yield session


OUTPUT_CAP = 50_000
TOTAL_MEMORY = 768 * 2**20
# The settings of the kernel with small limits: read by the launcher when the kernel starts.
LIMITED_ENV = {
    "GRADER_SANDBOX_NPROC": "40",
    "GRADER_SANDBOX_OUTPUT_CHARS": str(OUTPUT_CAP),
    "GRADER_SANDBOX_TOTAL_MEMORY_BYTES": str(TOTAL_MEMORY),
    "GRADER_SANDBOX_CGROUP": "required",
    "GRADER_SANDBOX_CPU_SECONDS": "6",
    "SO3_CALL_TIME_LIMIT": "0.75",
    "SO3_CELL_TIMEOUT": "33",
}


@pytest.fixture(scope="module")
def limited(sandbox_config: Config, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Kernel]:
    """One sandboxed kernel started with the small limits of ``LIMITED_ENV``, shared by the
    tests of those limits, each probing one of them; its first cell is ``NAMESPACE_PROBE``
    (what it printed is ``first``). The test of the CPU limit ends it: it is the last of them
    in this file."""
    saved = {name: os.environ.get(name) for name in LIMITED_ENV}
    os.environ.update(LIMITED_ENV)
    try:
        session = Kernel(sandbox_config, tmp_path_factory.mktemp("limited"), timeout=120)
        with session.client.setup_kernel():
            session.first = session.run(NAMESPACE_PROBE)
            yield session
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def test_kernel_spec_is_the_sandbox(sandbox_config: Config, kernel: Kernel) -> None:
    assert sandbox_config.KernelManager.transport == "ipc"
    assert kernel.client.km.kernel_name == KERNEL_NAME
    assert Path(kernel.client.km.kernel_spec.resource_dir) == SANDBOX / "kernels" / KERNEL_NAME
    launcher_cmd = _cmdline(kernel.launcher.pid)
    assert str(LAUNCHER).encode() in launcher_cmd.replace(b"kernels/grader-sandbox/../../", b"")
    assert b"bwrap" in b"".join(_cmdline(p) for p in host_pids("--unshare-net"))


def test_code_runs_numpy_and_sympy_import(kernel: Kernel) -> None:
    out, error = kernel.run(
        "import numpy as np, sympy as sp\n"
        "x = sp.symbols('x')\n"
        "print(int(np.arange(5).sum()), sp.simplify(sp.sin(x)**2 + sp.cos(x)**2))"
    )
    assert error is None
    assert out.split() == ["10", "1"]


def test_names_the_notebook_defines_do_not_reach_the_startup_file(kernel: Kernel) -> None:
    """The startup file's output cap and import hook run with globals of their own: a notebook
    that defines `len`, `isinstance` or `type` still prints, and still imports."""
    out, error = kernel.run(
        "len = isinstance = type = getattr = None\nimport colorsys\nprint('still printing')\n"
        "del len, isinstance, type, getattr"
    )
    assert (out, error) == ("still printing\n", None)


def test_solutions_are_not_importable(kernel: Kernel) -> None:
    on_host = subprocess.run([sys.executable, "-c", "import solutions"], cwd=REPO, timeout=60)
    assert on_host.returncode == 0  # importable from the repository on the host ...
    out, error = kernel.run(f"import sys\nsys.path.insert(0, {str(REPO)!r})\nimport solutions")
    assert error == "ModuleNotFoundError"  # ... not inside, even with the repository on the path


def test_no_network_loopback_or_external(kernel: Kernel) -> None:
    address = host_ip()
    with socket.create_server(("0.0.0.0", 0)) as server:
        port = server.getsockname()[1]
        server.settimeout(5)
        # The listener is reachable from the host, on loopback and on the external address.
        targets = ["127.0.0.1"] + ([address] if address else [])
        for target in targets:
            socket.create_connection((target, port), timeout=5).close()
            server.accept()[0].close()
        if address is None:
            targets.append("192.0.2.1")  # no external address here: some non-loopback one
        for target in targets:
            out, error = kernel.run(
                f"import socket\nsocket.create_connection(({target!r}, {port}), timeout=5)"
            )
            assert error in {"ConnectionRefusedError", "OSError", "TimeoutError"}, (target, error)
        server.settimeout(0.5)
        with pytest.raises(TimeoutError):
            server.accept()  # nothing from the kernel arrived
    out, error = kernel.run("import socket\nsocket.getaddrinfo('pypi.org', 443)")
    assert error == "gaierror"


def test_repository_is_not_readable(kernel: Kernel) -> None:
    paths = {
        "solutions": REPO / "solutions",
        "grader": REPO / "grader",
        "notebooks": REPO / "notebooks",
    }
    for path in paths.values():
        assert path.is_dir()  # present on the host ...
    for name, path in paths.items():
        out, error = kernel.run(f"import os\nos.listdir({str(path)!r})")
        assert error in {"FileNotFoundError", "PermissionError"}, name  # ... absent inside
    for path in [REPO / "Makefile", REPO / "solutions" / "__init__.py"]:
        assert path.is_file()
        out, error = kernel.run(f"open({str(path)!r}).read()")
        assert error in {"FileNotFoundError", "PermissionError"}, path


def test_writes_only_in_scratch_copy(kernel: Kernel, workdir: Path) -> None:
    token = uuid.uuid4().hex
    out, error = kernel.run(
        "import os\n"
        "print(open('data.txt').read().strip(), os.getcwd())\n"
        f"with open('result.txt', 'w') as f:\n    f.write({token!r})\n"
        "print(open('result.txt').read())"
    )
    assert error is None
    assert out.split() == ["submitted", str(workdir), token]
    # The kernel wrote into its scratch copy; the submitted folder itself is untouched.
    assert not (workdir / "result.txt").exists()
    outside = [workdir.parent / "outside.txt", REPO / "outside.txt", REPO / "grader" / "x.txt"]
    for target in outside:
        out, error = kernel.run(f"open({str(target)!r}, 'w').write('x')")
        assert error in {"FileNotFoundError", "PermissionError", "OSError"}, target
        assert not target.exists()


def test_no_new_user_namespaces(kernel: Kernel) -> None:
    unshare = shutil.which("unshare")
    assert unshare is not None
    on_host = subprocess.run([unshare, "--user", "true"], timeout=60)
    assert on_host.returncode == 0  # the host permits user namespaces ...
    out, error = kernel.run(
        f"import subprocess\nprint(subprocess.run([{unshare!r}, '--user', 'true']).returncode)"
    )
    assert error is None
    assert int(out) != 0  # ... the kernel may not make one (no way to gain capabilities)


def test_memory_bomb_raises_memory_error(limited: Kernel) -> None:
    out, error = limited.run("import numpy as np\na = np.ones(2**29)  # 4 GiB")
    assert error == "MemoryError"
    out, error = limited.run("b = bytearray(4 * 2**30)")
    assert error == "MemoryError"
    assert limited.run("print('alive')") == ("alive\n", None)


def test_process_count_is_capped(limited: Kernel) -> None:
    """Forks are refused below GRADER_SANDBOX_NPROC (40 here), as the host sees the kernel's
    pid namespace while the children live; the cell then ends them itself (a next cell could
    not start: the kernel needs a thread for it), so that the later probes can fork."""
    cap = int(LIMITED_ENV["GRADER_SANDBOX_NPROC"])
    pid = kernel_host_pid(limited)
    before = len(pids_in_namespace_of(pid))
    counts: list[int] = []
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            counts.append(len(pids_in_namespace_of(pid)))
            time.sleep(0.02)

    sampler = threading.Thread(target=sample)
    sampler.start()
    try:
        out, error = limited.run(
            "import os, signal, time\n"
            "children = []\n"
            "for _ in range(500):\n"
            "    try:\n"
            "        child = os.fork()\n"
            "    except OSError:\n"
            "        break\n"
            "    if child == 0:\n"
            "        time.sleep(60)\n"
            "        os._exit(0)\n"
            "    children.append(child)\n"
            "time.sleep(0.5)  # the host counts them\n"
            "for child in children:\n"
            "    os.kill(child, signal.SIGKILL)\n"
            "print(len(children), sum(os.waitpid(child, 0)[0] == child for child in children))"
        )
    finally:
        done.set()
        sampler.join()
    assert error is None, out
    started, ended = map(int, out.split())
    assert 0 < started < cap and ended == started
    assert before + started <= max(counts) <= cap
    assert len(pids_in_namespace_of(pid)) == before


def start_child(session: Kernel) -> str:
    """Start, from the kernel, a process in a session of its own that would sleep for 1000 s;
    return the marker on its command line, once the host sees it."""
    marker = f"sandbox-child-{uuid.uuid4().hex}"
    out, error = session.run(
        "import subprocess, sys\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(1000)', "
        f"{marker!r}], start_new_session=True)\n"
        "print(child.pid)"
    )
    assert error is None, out
    assert wait_until(lambda: len(host_pids(marker)) == 1)  # visible from the host
    return marker


def test_children_are_killed_with_the_kernel(sandbox_config: Config, tmp_path: Path) -> None:
    """A kernel killed as jupyter_client kills one that does not stop: its children, the
    launcher and the kernel end. (At a shutdown: the scratch test's kernel.)"""
    session = Kernel(sandbox_config, tmp_path)
    with session.client.setup_kernel():
        launcher = session.launcher
        pid = kernel_host_pid(session)
        marker = start_child(session)
        # What jupyter_client does when a kernel does not stop: SIGKILL to its process group.
        os.killpg(session.launcher.pid, signal.SIGKILL)
        assert wait_until(lambda: session.launcher.poll() is not None)
    assert wait_until(lambda: not host_pids(marker))
    assert launcher.wait(timeout=30) is not None
    assert wait_until(lambda: not Path(f"/proc/{pid}").exists())


LOUD = """import sys
from IPython.display import display
for _ in range(100):
    print("x" * 999_999)  # 100 MB in all
    sys.stderr.write("e" * 10_000)
for _ in range(50):
    display({"text/plain": "d" * 100_000}, raw=True)
"y" * 10_000_000
"""


def test_the_kernel_drops_output_beyond_its_cap_before_sending_it(limited: Kernel) -> None:
    """A cell that prints 100 MB, writes to stderr, displays 5 MB and ends in a 10 MB value:
    the grading process receives the first OUTPUT_CAP characters (stream, display and result
    output counted together, as preprocessors.SafeExecute counts them) and one notice; the next
    cell has its own allowance."""
    cell = limited.cell(LOUD)
    kinds = [o.output_type for o in cell.outputs]
    assert "error" not in kinds, cell.outputs
    sizes = [
        len(o.text) if o.output_type == "stream" else len(o.data["text/plain"])
        for o in cell.outputs
    ]
    text = "".join(o.get("text", "") for o in cell.outputs)
    notice = f"[output cut in the kernel: more than {OUTPUT_CAP} characters in this cell]"
    assert text.count(notice) == 1
    assert OUTPUT_CAP <= sum(sizes) <= OUTPUT_CAP + len(notice) + 2
    assert "display_data" not in kinds and "execute_result" not in kinds
    out, error = limited.run("print('z' * 20_000)\n'w' * 20_000")
    assert (out, error) == ("z" * 20_000 + "\n", None)
    result = limited.nb.cells[-1].outputs[-1]
    assert result.output_type == "execute_result"
    assert result.data["text/plain"] == repr("w" * 20_000)


def test_a_virtual_environment_behind_a_link_is_one_mount(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A virtual environment reached through a symbolic link (a worktree's .venv) is mounted
    once, at its real path, with the link beside it: the stubs over hidden packages, bound at
    the real path, cover what the kernel imports through the link."""
    launch = _launch_module()
    real = Path(sys.prefix).resolve()
    link = tmp_path / "link" / ".venv"
    link.parent.mkdir()
    link.symlink_to(real)
    monkeypatch.setattr(sys, "prefix", str(link))
    args = launch._python_binds(set())
    assert args[-3:] == ["--symlink", str(real), str(link)]
    assert args.count(str(link)) == 1  # no bind mount of its own
    assert args[args.index(str(real)) - 1] == "--ro-bind"


def test_cell_timeout_interrupts_and_the_kernel_goes_on(limited: Kernel) -> None:
    """nbgrader's per-cell timeout (here 1 s) interrupts the kernel (as a message, the kernel
    being in its own session); the next cell still runs. Of the grading process's settings (the
    kernel was started with SO3_CALL_TIME_LIMIT and SO3_CELL_TIMEOUT set), the CPU time per call
    reaches the kernel's cleared environment, and no other."""
    client = limited.client
    timeout, interrupt = client.timeout, client.interrupt_on_timeout
    client.timeout, client.interrupt_on_timeout = 1, True
    try:
        started = time.monotonic()
        out, error = limited.run("import time\ntime.sleep(60)")
        assert error == "KeyboardInterrupt" and time.monotonic() - started < 30
    finally:
        client.timeout, client.interrupt_on_timeout = timeout, interrupt
    out, error = limited.run("print('still running')")
    assert (out, error) == ("still running\n", None)
    out, error = limited.run(
        "import os\nprint(os.environ.get('SO3_CALL_TIME_LIMIT'), "
        "os.environ.get('SO3_CELL_TIMEOUT'))"
    )
    assert (out, error) == (f"{LIMITED_ENV['SO3_CALL_TIME_LIMIT']} None\n", None)


PORTS = ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")


def _write_connection(path: Path, transport: str, ip: str) -> None:
    """A connection file of its own ports 1 to 5 (a kernel can start with it)."""
    info = {"transport": transport, "ip": ip, "key": "", "signature_scheme": "hmac-sha256"}
    info.update({name: port for port, name in enumerate(PORTS, start=1)})
    path.write_text(json.dumps(info))


def test_launcher_rejects_tcp_transport(tmp_path: Path) -> None:
    connection = tmp_path / "kernel.json"
    _write_connection(connection, "tcp", "127.0.0.1")
    result = subprocess.run(
        [sys.executable, str(LAUNCHER), "-f", str(connection)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "expected 'ipc'" in result.stderr


@contextlib.contextmanager
def launcher_files(tmp_path: Path, name: str) -> Iterator[tuple[Path, Path, Path]]:
    """A launcher's runtime folder (removed after), its working folder (a submission's) and
    its connection file (ipc, into the runtime folder)."""
    runtime = Path(tempfile.mkdtemp(prefix=f"sandbox-{name}-"))
    work = tmp_path / "submitted" / "alice" / "so3-exp-log"
    work.mkdir(parents=True)
    try:
        connection = runtime / "kernel.json"
        _write_connection(connection, "ipc", str(runtime / "kernel"))
        yield runtime, work, connection
    finally:
        shutil.rmtree(runtime, ignore_errors=True)


@pytest.mark.parametrize("delay", [0.02, 0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, "running"])
def test_a_launcher_told_to_stop_at_any_moment_leaves_nothing(tmp_path: Path, delay) -> None:
    """SIGTERM (what the launcher gets when the grading process dies) while it sets up, starts
    or runs the sandbox (``running``: once the kernel listens on its five sockets): it ends,
    and no process of its sandbox and none of its scratch files are left."""
    with launcher_files(tmp_path, "stop") as (runtime, work, connection):
        launcher = subprocess.Popen(
            [sys.executable, str(LAUNCHER), "-f", str(connection)],
            cwd=work,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        if delay == "running":
            sockets = [runtime / f"kernel-{port}" for port in range(1, len(PORTS) + 1)]
            assert wait_until(lambda: all(map(os.path.exists, sockets)), 60)  # the links resolve
        else:
            time.sleep(delay)
        launcher.send_signal(signal.SIGTERM)
        launcher.wait(timeout=60)

        def left() -> list[str]:
            found = []
            for entry in Path("/proc").iterdir():
                try:
                    cmdline = (entry / "cmdline").read_bytes()
                except OSError:
                    continue
                if entry.name.isdigit() and str(work).encode() in cmdline:
                    found.append(cmdline.replace(b"\0", b" ")[:120].decode(errors="replace"))
            return found

        assert wait_until(lambda: not left(), 30), left()
        scratch = list(Path(tempfile.gettempdir()).glob(f"grader-sandbox-{launcher.pid}-*"))
        assert not scratch, scratch


def test_a_launcher_whose_grading_process_died_before_it_ran_starts_nothing(
    tmp_path: Path,
) -> None:
    """The process that launched the kernel (jupyter_client's ``JPY_PARENT_PID``) is gone when
    the launcher starts (so its parent is another): it says so and starts no sandbox."""
    gone = subprocess.Popen(["true"])
    gone.wait()
    with launcher_files(tmp_path, "orphan") as (runtime, work, connection):
        result = subprocess.run(
            [sys.executable, str(LAUNCHER), "-f", str(connection)],
            cwd=work,
            env={**os.environ, "JPY_PARENT_PID": str(gone.pid)},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 2, result.stderr
        assert "the grading process ended before the kernel started" in result.stderr
        assert not list(runtime.glob("kernel-*"))  # no link to a socket: nothing was started


def test_the_launcher_ends_a_kernel_at_its_wall_clock_limit(tmp_path: Path) -> None:
    """A kernel that outlives GRADER_SANDBOX_WALL_SECONDS (here an idle one, with no client) is
    ended by its launcher, which says why on stderr and in the status file beside the
    connection file; nothing of the sandbox is left."""
    with launcher_files(tmp_path, "wall") as (runtime, work, connection):
        started = time.monotonic()
        launcher = subprocess.Popen(
            [sys.executable, str(LAUNCHER), "-f", str(connection)],
            cwd=work,
            env={**os.environ, "GRADER_SANDBOX_WALL_SECONDS": "2"},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        _, stderr = launcher.communicate(timeout=120)
        seconds = time.monotonic() - started
        assert launcher.returncode == 128 + signal.SIGKILL, stderr
        assert 2 <= seconds < 60
        text = "the kernel ran longer than the sandbox's wall-clock limit (2 s) and was ended"
        assert f"grader sandbox: {text}" in stderr
        status = json.loads((runtime / "kernel.json.sandbox").read_text())
        assert status["findings"] == [{"kind": "sandbox_wall_time", "text": text}]
        assert not list(Path(tempfile.gettempdir()).glob(f"grader-sandbox-{launcher.pid}-*"))
        assert not list(runtime.glob("kernel-*"))  # the links to the sockets


# Every mount the kernel may write to, from its /proc/self/mountinfo: beside /proc, /dev/pts and
# the device nodes bubblewrap binds into /dev, only the scratch may be there.
WRITABLE_MOUNTS = """import json, os
DEVICES = {"/dev/null", "/dev/zero", "/dev/full", "/dev/random", "/dev/urandom", "/dev/tty"}
found = []
for line in open("/proc/self/mountinfo"):
    left, right = line.split(" - ", 1)
    fields, (fstype, source, options) = left.split(), right.split()[:3]
    if "rw" in fields[5].split(",") and fstype not in ("proc", "devpts"):
        if fields[4] not in DEVICES:
            found.append([fields[4], fstype, source, options, os.stat(fields[4]).st_dev])
print(json.dumps(found))
"""
# Files of 100 MiB each (under the 128 MiB per-file limit), 4000 MiB in all, spread over every
# writable place: the writes stop at the scratch's size.
FILL_BYTES = """import errno, os
places = [".", "/tmp", "/dev/shm", {ipc!r}]
block = memoryview(b"\\1" * (100 * 2**20))
written, made, failure = 0, [], "none"
try:
    for i in range(40):
        path = os.path.join(places[i % 4], f"fill-{{i}}.bin")
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o600)
        made.append(path)
        try:
            view = block
            while view:
                count = os.write(fd, view)
                written, view = written + count, view[count:]
        finally:
            os.close(fd)
except OSError as error:
    failure = errno.errorcode[error.errno]
print(written, failure, len(made))
"""
# The big files go; then empty files until the number of files is refused, in the working folder
# and, once it is refused there, in /tmp.
FILL_FILES = """import errno, os
for name in os.listdir("."):
    if name.startswith("fill-"):
        os.remove(name)
for place in ("/tmp", "/dev/shm", {ipc!r}):
    for name in os.listdir(place):
        if name.startswith("fill-"):
            os.remove(os.path.join(place, name))
os.mkdir("many")
made, failure = 0, "none"
try:
    while made < 1_000_000:
        os.close(os.open(f"many/{{made}}", os.O_WRONLY | os.O_CREAT, 0o600))
        made += 1
except OSError as error:
    failure = errno.errorcode[error.errno]
try:
    open("/tmp/one-more", "w").close()
    elsewhere = "allowed"
except OSError as error:
    elsewhere = errno.errorcode[error.errno]
print(made, failure, elsewhere)
"""
LOUD_STDERR = """import os, sys
for _ in range(3):
    os.write(sys.stderr.fileno(), b"e" * 2**20)  # the launcher's stream, not the notebook's
import shutil
shutil.rmtree("many")
print("alive")
"""


def _blocks_below(folder: Path) -> tuple[int, int]:
    """(entries, allocated bytes) below ``folder`` as the host sees it."""
    entries = blocks = 0
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            entries += 1
            blocks += os.lstat(os.path.join(dirpath, name)).st_blocks * 512
    return entries, blocks


def test_the_scratch_bounds_what_the_kernel_writes_in_all(
    sandbox_config: Config, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """Everything the kernel can write (its working folder, /tmp, /dev/shm, its ipc folder) is
    one tmpfs of 512 MiB and 10000 files, seen by its launcher only: files under the per-file
    limit are refused at 512 MiB in all, empty files at 10000; the host's disk holds none of
    it, the kernel lives on, the launcher records both findings (and the output it dropped
    from the kernel's standard error), and nothing is left once the kernel has been shut down:
    neither the scratch nor its children (one, in a session of its own), the launcher or the
    kernel."""
    launch = _launch_module()
    limits = launch.limits_from_env()
    assert (limits["scratch"], limits["scratch_files"]) == (512 * 2**20, 10_000)
    assert limits["fsize"] == 128 * 2**20 and limits["log"] == 2**20
    session = Kernel(sandbox_config, tmp_path, timeout=120)
    with session.client.setup_kernel():
        launcher = session.launcher
        pid = kernel_host_pid(session)
        marker = start_child(session)
        info = session.client.km.get_connection_info()
        links = [f"{info['ip']}-{info[name]}" for name in info if name.endswith("_port")]
        assert len(links) == 5 and all(os.path.islink(link) for link in links)
        ipc = os.path.dirname(info["ip"])
        status_file = Path(session.client.km.connection_file + ".sandbox")
        (top,) = Path(tempfile.gettempdir()).glob(f"grader-sandbox-{launcher.pid}-*")
        out, error = session.run(WRITABLE_MOUNTS)
        assert error is None, out
        mounts = json.loads(out)
        assert sorted(m[0] for m in mounts) == sorted(["/dev/shm", "/tmp", ipc, str(tmp_path)])
        assert len({m[4] for m in mounts}) == 1  # one file system
        for _point, fstype, source, options, _dev in mounts:
            assert (fstype, source) == ("tmpfs", "grader-sandbox")
            assert {"size=524288k", "nr_inodes=10000"} <= set(options.split(","))

        def found() -> set[str]:
            try:
                return {f["kind"] for f in json.loads(status_file.read_text())["findings"]}
            except (OSError, ValueError):
                return set()

        out, error = session.run(FILL_BYTES.format(ipc=ipc))
        assert error is None, out
        # The launcher looks at the scratch every 0.25 s: while the files are there.
        assert wait_until(lambda: "sandbox_disk_bytes" in found())
        written, failure, made = out.split()
        assert failure == "ENOSPC"
        assert 500 * 2**20 < int(written) <= 512 * 2**20 and int(made) == 6
        # The host's view of the scratch folder: empty, while the kernel holds 512 MiB in it.
        assert _blocks_below(top) == (0, 0)
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # the submission: untouched

        out, error = session.run(FILL_FILES.format(ipc=ipc))
        assert error is None, out
        # (before it, IPython may say that its history database could not be written)
        made, failure, elsewhere = out.splitlines()[-1].split()
        assert (failure, elsewhere) == ("ENOSPC", "ENOSPC")
        assert 9_900 < int(made) < 10_000
        assert wait_until(lambda: "sandbox_disk_files" in found())

        out, error = session.run(LOUD_STDERR)
        assert (out, error) == ("alive\n", None)
    assert wait_until(lambda: not host_pids(marker))
    assert launcher.wait(timeout=30) is not None
    assert wait_until(lambda: not Path(f"/proc/{pid}").exists())
    err = capfd.readouterr().err
    assert 2**20 - 2**16 < err.count("e" * 1000) * 1000 <= 2**20
    findings = json.loads(status_file.read_text())["findings"]
    status_file.unlink()
    texts = {f["kind"]: f["text"] for f in findings}
    assert set(texts) == {"sandbox_disk_bytes", "sandbox_disk_files", "sandbox_log"}
    assert "wrote more than its sandbox holds (512 MiB in all" in texts["sandbox_disk_bytes"]
    assert "(10000 files and folders in all" in texts["sandbox_disk_files"]
    assert "more than 1 MiB to its standard output and error" in texts["sandbox_log"]
    for text in texts.values():
        assert f"grader sandbox: {text}" in err
    assert not top.exists()
    assert not [link for link in links if os.path.lexists(link)]  # the links to the sockets


def test_launcher_refuses_the_repository_as_working_directory(tmp_path: Path) -> None:
    connection = tmp_path / "kernel.json"
    _write_connection(connection, "ipc", str(tmp_path / "kernel-ipc"))
    result = subprocess.run(
        [sys.executable, str(LAUNCHER), "-f", str(connection)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "refusing to sandbox working directory" in result.stderr
    assert not list(tmp_path.glob("kernel-ipc-*"))


COURSE_CONFIG = REPO / "grader" / "nbgrader_config.py"
CLOCK_SETTINGS = ("SO3_CELL_TIMEOUT", "SO3_OUTPUT_TIMEOUT", "SO3_CALL_TIME_LIMIT")


def test_the_course_configuration_reads_its_clock_limits(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """grader/nbgrader_config.py: SO3_CELL_TIMEOUT and SO3_OUTPUT_TIMEOUT are nbgrader's cell
    time-out and output wait (60 s and 30 s unset); a bad value of a clock setting stops the
    configuration with the setting's name, before any kernel starts. (Loaded in this process,
    which has imported nbformat already; what the files set in the environment is put back.)"""
    for name in (*CLOCK_SETTINGS, "GRADER_SANDBOX_OUTPUT_CHARS", "JUPYTER_PATH"):
        monkeypatch.delenv(name, raising=False)  # put back as it was after the test
    cases = [
        {},
        {"SO3_CELL_TIMEOUT": "9", "SO3_OUTPUT_TIMEOUT": "7", "SO3_CALL_TIME_LIMIT": "0.5"},
        {"SO3_OUTPUT_TIMEOUT": "0"},
        {"SO3_CALL_TIME_LIMIT": "-2"},
    ]
    found: list[object] = []
    for case in cases:
        for name in CLOCK_SETTINGS:
            monkeypatch.delenv(name, raising=False)
        for name, value in case.items():
            monkeypatch.setenv(name, value)
        try:
            c = PyFileConfigLoader(str(COURSE_CONFIG)).load_config()
            found.append([c.Execute.timeout, c.Execute.iopub_timeout])
        except ValueError as error:
            found.append(str(error))
    assert found[:2] == [[60, 30], [9, 7]]
    assert str(found[2]).startswith("SO3_OUTPUT_TIMEOUT must be a positive whole number"), found
    assert str(found[3]).startswith("SO3_CALL_TIME_LIMIT must be a positive number"), found


def test_scipy_is_hidden_numpy_sympy_mpmath_ipython_are_not(kernel: Kernel) -> None:
    import scipy.linalg  # noqa: F401  (importable on the host ...)

    base_site = Path(sys.base_prefix) / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}"
    attempts = {
        "import scipy": "import scipy",
        "import scipy.linalg": "import scipy.linalg",
        "Rotation": "from scipy.spatial.transform import Rotation",
        # ... not from the base interpreter's copy either, with its folder first on the path.
        "base": f"import sys\nsys.path.insert(0, {str(base_site / 'site-packages')!r})\n"
        "import scipy.linalg",
    }
    for name, code in attempts.items():
        out, error = kernel.run(code)
        assert error == "ImportError", name
    # ipykernel's debugger (UNUSED_PACKAGES) too; breakpoint() does nothing, as it did with it.
    assert kernel.run("print(breakpoint())\nimport debugpy") == ("None\n", "ImportError")
    out, error = kernel.run(
        "import importlib.metadata as md, numpy, sympy, mpmath, IPython\n"
        "print(numpy.__version__ == md.version('numpy'))\n"
        "print(sympy.__version__ == md.version('sympy'))\n"
        "print(len(md.entry_points(group='console_scripts')) > 0, md.version('scipy'))\n"
        "import os, scipy\n"
    )
    assert error == "ImportError"
    assert out.split() == ["True", "True", "True", "None"]
    out, error = kernel.run(
        "import os, sys\n"
        "site = [p for p in sys.path if p.endswith('site-packages')][-1]\n"
        "print(os.listdir(os.path.join(site, 'scipy')), os.listdir(site + '/scipy.libs'))\n"
        "open(os.path.join(site, 'scipy', 'linalg.py'), 'w')"
    )
    assert error in {"OSError", "PermissionError"}  # read-only
    assert out.splitlines()[0] == "['__init__.py'] []"


def _launch_module():
    spec = importlib.util.spec_from_file_location("grader_sandbox_launch", LAUNCHER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hidden_packages_setting_and_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    launch = _launch_module()
    monkeypatch.delenv("GRADER_SANDBOX_HIDE", raising=False)
    assert launch.hidden_from_env() == launch.HIDDEN_PACKAGES == ("scipy",)
    monkeypatch.setenv("GRADER_SANDBOX_HIDE", " scipy, sklearn ,")
    assert launch.hidden_from_env() == ("scipy", "sklearn")
    monkeypatch.setenv("GRADER_SANDBOX_HIDE", "")
    assert launch.hidden_from_env() == ()
    monkeypatch.setenv("GRADER_SANDBOX_HIDE", "scipy/linalg")
    with pytest.raises(launch.SandboxError, match="import names"):
        launch.hidden_from_env()
    import scipy

    installed = Path(scipy.__file__).resolve().parent  # the launcher resolves links too
    hidden = launch.hidden_paths(("scipy",), launch.package_dirs())
    names = {path.name for path in hidden if path.parent == installed.parent}
    assert {"scipy", "scipy.libs", f"scipy-{scipy.__version__}.dist-info"} <= names
    assert not [p for p in hidden if not p.name.startswith("scipy")]  # numpy, scipy_foo... stay


SECCOMP_PROBE = """import ctypes, errno, os, socket
libc = ctypes.CDLL(None, use_errno=True)
def call(name, *args):
    result = getattr(libc, name)(*args)
    print(name, result, errno.errorcode.get(ctypes.get_errno(), 0) if result == -1 else "ok")
call("ptrace", 0, 0, 0, 0)  # PTRACE_TRACEME
call("unshare", 0x10000000)  # CLONE_NEWUSER
call("unshare", 0x40000000)  # CLONE_NEWNET
call("personality", ctypes.c_ulong(0x0040000))  # ADDR_NO_RANDOMIZE
call("io_uring_setup" if hasattr(libc, "io_uring_setup") else "syscall", 425, 8, 0)
call("syscall", 321, 0, 0, 0)  # bpf
for family in ("AF_INET", "AF_INET6", "AF_PACKET", "AF_ALG", "AF_VSOCK", "AF_NETLINK"):
    try:
        kind = socket.SOCK_DGRAM if family in ("AF_INET", "AF_INET6") else socket.SOCK_RAW
        socket.socket(getattr(socket, family), kind).close()
        print(family, "ok")
    except OSError as err:
        print(family, errno.errorcode[err.errno])
with socket.socket(socket.AF_UNIX) as unix:
    print("AF_UNIX ok", len(socket.socketpair()))
print("personality query", libc.personality(ctypes.c_ulong(0xFFFFFFFF)))
print([line.split()[1] for line in open("/proc/self/status") if line.startswith("Seccomp:")][0])
links = []
for fd in os.listdir("/proc/self/fd"):
    try:
        links.append(os.readlink("/proc/self/fd/" + fd))
    except FileNotFoundError:  # the descriptor of the listing itself
        pass
print(len(links) > 3, [link for link in links if "memfd" in link])
"""


def test_seccomp_filter_denies_calls_with_errors(kernel: Kernel) -> None:
    out, error = kernel.run(SECCOMP_PROBE)
    assert error is None, out
    lines = out.splitlines()
    assert lines[:12] == [
        "ptrace -1 EPERM",
        "unshare -1 EPERM",  # without the filter: ENOSPC (--disable-userns)
        "unshare -1 EPERM",
        "personality -1 EPERM",
        "syscall -1 EPERM",  # io_uring_setup
        "syscall -1 EPERM",  # bpf
        "AF_INET EAFNOSUPPORT",
        "AF_INET6 EAFNOSUPPORT",
        "AF_PACKET EAFNOSUPPORT",
        "AF_ALG EAFNOSUPPORT",
        "AF_VSOCK EAFNOSUPPORT",
        "AF_NETLINK ok",  # libzmq needs it (it aborts when getifaddrs fails)
    ]
    assert lines[12:14] == ["AF_UNIX ok 2", "personality query 0"]
    assert lines[14] == "2"  # Seccomp: 2, a filter is loaded
    assert lines[15] == "True []"  # the filter's memfd was not inherited by the kernel
    # Threads, subprocesses and fork still work (they use clone, with clone3 giving ENOSYS).
    out, error = kernel.run(
        "import os, subprocess, threading\n"
        "t = threading.Thread(target=print, args=('thread',)); t.start(); t.join()\n"
        "print(subprocess.run(['true']).returncode)\n"
        "pid = os.fork()\n"
        "if pid == 0:\n    os._exit(7)\n"
        "print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))"
    )
    assert (out.split(), error) == (["thread", "0", "7"], None)


def test_seccomp_filter_compiles_only_with_python3_seccomp() -> None:
    launch = _launch_module()
    fd = launch.seccomp_program()
    try:
        program = os.read(fd, 1 << 16)
    finally:
        os.close(fd)
    assert len(program) > 0 and len(program) % 8 == 0  # struct sock_filter: 8 bytes each
    # An interpreter without libseccomp's bindings (this virtual environment's): a clear error.
    with pytest.raises(launch.SandboxError, match="python3-seccomp"):
        launch.seccomp_program(python=sys.executable)


UNPRIVILEGED_DRIVER = """import os, socket, sys
from pathlib import Path
sys.path.insert(0, {repo!r})
import grader  # before nbformat: jsonschema without the grammars (grader/__init__.py)
from tests.test_sandbox import CONFIG_FILE, Kernel
from traitlets.config.loader import PyFileConfigLoader

print("DRIVER", os.getuid(), len(open({makefile!r}).read()) > 0)
work = Path(os.environ["HOME"]) / "submitted" / "alice" / "so3-exp-log"
work.mkdir(parents=True)
kernel = Kernel(PyFileConfigLoader(str(CONFIG_FILE)).load_config(), work)
with socket.create_server(("127.0.0.1", 0)) as server, kernel.client.setup_kernel():
    port = server.getsockname()[1]
    for code in [
        "import os\\nprint(os.getuid(), os.getcwd())",
        "open({makefile!r}).read()",
        "import os\\nos.listdir({grader!r})",
        f"import socket\\nsocket.create_connection(('127.0.0.1', {{port}}), timeout=5)",
        "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('Seccomp:')][0])",
        "import scipy",
        "import os\\nst = os.statvfs('.')\\nprint(st.f_blocks * st.f_frsize, st.f_files)",
        "open('/dev/written-by-the-kernel', 'w')",
    ]:
        print("KERNEL", kernel.run(code))
"""


def _readable_copy(dest: Path) -> Path:
    """What the unprivileged grader reads, copied to ``dest`` with modes anyone may read (the
    clone itself may sit in a folder only its owner may enter, e.g. under /root or made by
    ``mktemp -d``): the grading part of the course, this module and its helpers, the Makefile."""
    copy_course(dest, with_solutions=False)
    (dest / "tests").mkdir()
    for name in ("test_sandbox.py", "course_copy.py", "unprivileged.py"):
        shutil.copy(REPO / "tests" / name, dest / "tests" / name)
    shutil.copy(REPO / "Makefile", dest / "Makefile")
    for path in [dest, *dest.rglob("*")]:
        if path.is_dir():
            path.chmod(0o755)
        elif not path.is_symlink():
            path.chmod(0o755 if path.stat().st_mode & stat.S_IXUSR else 0o644)
    return dest


def test_unprivileged_grader_runs_the_sandbox() -> None:
    """The launcher run by an ordinary user: one bubblewrap makes the user namespace. The test
    sets up what that user reads in a place it can read (``_readable_copy``), and runs the
    interpreter of the virtual environment at its real path. As root (CI), the test drops to
    an unprivileged uid; a Python installation that uid could not reach (the base interpreter
    under /root, mode 0700; a virtual environment inside a clone in a closed folder) is shown
    at its own path in a private mount namespace, in a traversable folder: what a grading
    machine with its Python where its grader can read it has."""
    home = Path(tempfile.mkdtemp(prefix="sandbox-unprivileged-"))
    try:
        repo = _readable_copy(home / "course")
        uid = os.getuid()
        (home / "driver.py").write_text(
            UNPRIVILEGED_DRIVER.format(
                repo=str(repo), makefile=str(repo / "Makefile"), grader=str(repo / "grader")
            )
        )
        env = {"HOME": str(home), "USER": "grader", "PATH": "/usr/bin:/bin", "LANG": "C.UTF-8"}
        if os.geteuid() == 0:
            uid = 1_900_000_000 + os.getpid()
            os.chown(home, uid, uid)
            home.chmod(0o755)
        command = as_user(
            [str(PYTHON), str(home / "driver.py")], uid=uid, gid=uid, env=env, stage=home / "stage"
        )
        result = subprocess.run(command, capture_output=True, text=True, timeout=180)
        assert result.returncode == 0, result.stdout + result.stderr
        lines = result.stdout.splitlines()
        assert lines[0] == f"DRIVER {uid} True"  # the grader itself can read its copy
        assert uid != 0
        kernel = [ast.literal_eval(line[len("KERNEL ") :]) for line in lines[1:]]
        workdir = home / "submitted" / "alice" / "so3-exp-log"
        assert kernel[0] == (f"{uid} {workdir}\n", None)  # its uid, not root, in the copy
        assert kernel[1][1] == "FileNotFoundError"
        assert kernel[2][1] == "FileNotFoundError"
        assert kernel[3][1] == "OSError"  # no IP socket (seccomp), no network (namespace)
        assert kernel[4] == ("2\n", None)
        assert kernel[5] == ("", "ImportError")
        assert kernel[6] == (f"{512 * 2**20} 10000\n", None)  # the scratch, also unprivileged
        assert kernel[7][1] in {"OSError", "PermissionError"}  # /dev is read-only
    finally:
        shutil.rmtree(home, ignore_errors=True)


def _cgroup_dir(pid: int, controller: str) -> Path:
    """The host folder of the cgroup of ``pid`` for a v1 ``controller`` (or v2 when absent)."""
    lines = Path(f"/proc/{pid}/cgroup").read_text().splitlines()
    own = {
        c: path for _h, cs, path in (line.split(":", 2) for line in lines) for c in cs.split(",")
    }
    if controller in own:
        return Path("/sys/fs/cgroup") / controller / own[controller].lstrip("/")
    unified = Path("/sys/fs/cgroup")
    if not (unified / "cgroup.controllers").exists():
        unified = unified / "unified"
    return unified / own[""].lstrip("/")


# Each child holds its memory until every child holds it or has been killed (no fixed sleep):
# then the parent closes the pipe the living ones wait on.
MEMORY_BOMB = """import os, select
ready, go = os.pipe(), os.pipe()
children = []
for index in range(8):
    pid = os.fork()
    if pid == 0:
        os.close(go[1])
        block = b"x" * (256 * 2**20)  # written, so resident: 256 MiB per child
        os.write(ready[1], bytes([index]))
        os.read(go[0], 1)  # until the parent closes the pipe
        os._exit(0)
    children.append(pid)
os.close(go[0])
statuses, held = {}, set()
while len(held | set(statuses)) < 8:
    if select.select([ready[0]], [], [], 0.05)[0]:
        held.update(os.read(ready[0], 8))
    for index, pid in enumerate(children):
        if index not in statuses:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done == pid:
                statuses[index] = status
os.close(go[1])
for index, pid in enumerate(children):
    if index not in statuses:
        statuses[index] = os.waitpid(pid, 0)[1]
killed = sum(os.WIFSIGNALED(s) and os.WTERMSIG(s) == 9 for s in statuses.values())
print(killed, sum(s == 0 for s in statuses.values()))
"""


def test_cgroup_bounds_the_total_memory_of_the_kernel(limited: Kernel) -> None:
    """Eight children of 256 MiB each, every one within the per-process address space (2 GiB):
    together 2 GiB, more than the kernel's cgroup (768 MiB) allows; the OOM killer of the
    cgroup stops them. (That the cgroup is removed with the kernel: the test of the CPU
    limit, which ends this kernel.)"""
    limit = TOTAL_MEMORY
    pid = kernel_host_pid(limited)
    memory = _cgroup_dir(pid, "memory")
    pids = _cgroup_dir(pid, "pids")
    assert memory.name == pids.name == f"grader-sandbox-{limited.launcher.pid}"
    v1 = (memory / "memory.limit_in_bytes").exists()
    limit_file = "memory.limit_in_bytes" if v1 else "memory.max"
    assert int((memory / limit_file).read_text()) == limit
    nproc = int(LIMITED_ENV["GRADER_SANDBOX_NPROC"])
    assert (pids / "pids.max").read_text().strip() == str(nproc + 8)
    out, error = limited.run(MEMORY_BOMB)
    assert error is None, out
    killed, finished = map(int, out.split())
    assert killed + finished == 8
    assert killed >= 5 and finished * 256 * 2**20 < limit
    peak = memory / ("memory.max_usage_in_bytes" if v1 else "memory.peak")
    assert int(peak.read_text()) <= limit
    out, error = limited.run("print('alive')")
    assert (out, error) == ("alive\n", None)  # the kernel itself was not the victim


def test_cgroup_fallback_says_why(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    launch = _launch_module()
    # A machine with a cgroup v2 hierarchy that gives its children no controllers.
    (tmp_path / "cgroup.controllers").write_text("cpu memory pids\n")
    (tmp_path / "cgroup.subtree_control").write_text("cpu\n")
    (tmp_path / "user.slice").mkdir()
    found = launch.cgroup_parents(tmp_path, "0::/user.slice\n")
    assert isinstance(found, str) and "no writable ancestor of /user.slice" in found
    (tmp_path / "cgroup.subtree_control").write_text("cpu memory pids\n")
    assert launch.cgroup_parents(tmp_path, "0::/user.slice\n") == ("v2", [tmp_path])
    monkeypatch.setattr(launch, "CGROUP_ROOT", tmp_path / "missing")
    monkeypatch.setenv("GRADER_SANDBOX_CGROUP", "required")
    with pytest.raises(launch.SandboxError, match="no cgroup for the kernel"):
        launch.make_cgroup(launch.limits_from_env())
    monkeypatch.setenv("GRADER_SANDBOX_CGROUP", "auto")
    assert launch.make_cgroup(launch.limits_from_env()) is None


# The first cell of a kernel: which names the user namespace holds beyond IPython's own.
NAMESPACE_PROBE = """print(sorted(set(get_ipython().user_ns) - set(get_ipython().user_ns_hidden)))
import sys
print(__doc__, "__file__" in globals(), [m in sys.modules for m in ("sympy", "mpmath")])
"""
STARTUP_PROBE = """import gc, sys, types
import mpmath, sympy
from sympy.algebras.quaternion import Quaternion
M = sympy.Matrix([[0, -1], [1, 0]])
x = sympy.symbols("x")
calls = {
    "Matrix.exp": lambda: M.exp(),
    "Matrix.log": lambda: M.log(),
    "sympy.exp": lambda: sympy.exp(M),
    "immutable": lambda: sympy.ImmutableMatrix(M).exp(),
    "analytic_func": lambda: M.analytic_func(sympy.exp(x), x),
    "mpmath.expm": lambda: mpmath.expm(mpmath.matrix([[0, -1], [1, 0]])),
    "mpmath.logm": lambda: mpmath.logm(mpmath.eye(2)),
    "mp.sqrtm": lambda: mpmath.mp.sqrtm(mpmath.eye(2)),
    "fp.expm": lambda: mpmath.fp.expm([[0, 1], [1, 0]]),
    "new context": lambda: mpmath.MPContext().expm(mpmath.eye(2)),
    "Quaternion": lambda: Quaternion(1, 0, 0, 0),
    "from_axis_angle": lambda: Quaternion.from_axis_angle((1, 0, 0), 1),
    "from_rotation_matrix": lambda: Quaternion.from_rotation_matrix(sympy.eye(3)),
    "rotate_point": lambda: Quaternion.rotate_point((1, 0, 0), (1, 0, 0, 0)),
}
for name, call in calls.items():
    try:
        call()
        print(name, "WORKS")
    except RuntimeError as error:
        print(name, error)
a, b, c = sympy.symbols("a b c")
W = sympy.Matrix([[0, -c, b], [c, 0, -a], [-b, a, 0]])
lemma = (W**3 + (a**2 + b**2 + c**2) * W).expand()
print("lemma", lemma.is_zero_matrix, (sympy.eye(3) + sympy.zeros(3) + sympy.diag(1, 2, 3))[2, 2])
originals = {
    ("sympy", "matrices", "matrixbase.py"): {"exp", "log", "analytic_func"},
    ("mpmath", "matrices", "calculus.py"): {"expm", "logm", "sqrtm", "cosm", "sinm", "powm"},
    ("sympy", "algebras", "quaternion.py"): {"__new__", "from_axis_angle", "to_rotation_matrix"},
}
left = [
    (o.co_filename, o.co_name)
    for o in gc.get_objects()
    for o in ([o.__code__] if isinstance(o, types.FunctionType) else [o])
    if isinstance(o, types.CodeType)
    and any(
        o.co_filename.endswith("/".join(f)) and o.co_name in names
        for f, names in originals.items()
    )
]
print("left", left)
"""
BLOCKED = {
    "Matrix.exp": "SymPy's Matrix.exp",
    "Matrix.log": "SymPy's Matrix.log",
    "sympy.exp": "SymPy's Matrix.exp",
    "immutable": "SymPy's Matrix.exp",
    "analytic_func": "SymPy's Matrix.analytic_func",
    "mpmath.expm": "mpmath's expm",
    "mpmath.logm": "mpmath's logm",
    "mp.sqrtm": "mpmath's sqrtm",
    "fp.expm": "mpmath's expm",
    "new context": "mpmath's expm",
    "Quaternion": "SymPy's Quaternion",
    "from_axis_angle": "SymPy's Quaternion",
    "from_rotation_matrix": "SymPy's Quaternion",
    "rotate_point": "SymPy's Quaternion",
}


def test_startup_file_blocks_sympy_and_mpmath_matrix_functions(limited: Kernel) -> None:
    """A fresh kernel: before its first cell, kernel_startup.py has replaced SymPy's Matrix.exp /
    log, its Quaternion and mpmath's matrix functions by functions that raise RuntimeError, left
    nothing in the user namespace, and no original function (or its code) is left anywhere;
    the matrix algebra of the exercise's part 4 still works."""
    out, error = limited.first  # its first cell
    assert error is None, out
    # Only IPython's own names, its own __doc__, no __file__; SymPy and mpmath are not imported
    # (a kernel that never imports them does not pay for them): the probe imports them later.
    assert out.splitlines() == [
        "[]",
        "Automatically created module for IPython interactive environment False [False, False]",
    ]
    out, error = limited.run(STARTUP_PROBE)
    assert error is None, out
    lines = out.splitlines()
    for line, (name, label) in zip(lines[:14], BLOCKED.items(), strict=True):
        expected = f"{label} is not available while grading: implement it with NumPy yourself"
        assert line == f"{name} {expected}"
    assert lines[14] == "lemma True 4"
    assert lines[15] == "left []"
    out, error = limited.run(f"open({_launch_module().STARTUP_PATH!r}, 'a')")
    assert error in {"OSError", "PermissionError"}  # mounted read-only


def test_a_notebook_that_imports_sympy_has_it_blocked_from_the_start(kernel: Kernel) -> None:
    """The shared kernel's working folder holds the notebook being graded, which imports SymPy:
    the startup file imported (and blocked) SymPy and mpmath before the first cell, while the
    kernel started, and still left nothing in the user namespace."""
    out, error = kernel.first
    assert error is None, out
    assert out.splitlines() == [
        "[]",
        "Automatically created module for IPython interactive environment False [True, True]",
    ]
    out, error = kernel.run("import sympy\nsympy.Matrix([[0, -1], [1, 0]]).exp()")
    assert error == "RuntimeError"


SHORTCUT_ANSWERS = {
    "sympy": (
        "import sympy\n\ndef exp_so3(w):\n"
        "    return np.array(sympy.Matrix(hat(w)).exp(), dtype=float)\n"
    ),
    "sympy_bound": (
        "import sympy\n_exp = sympy.Matrix.exp\n\ndef exp_so3(w):\n"
        "    return np.array(_exp(sympy.Matrix(hat(w))), dtype=float)\n"
    ),
    "mpmath": (
        "import mpmath\n\ndef exp_so3(w):\n"
        "    return np.array(mpmath.expm(mpmath.matrix(hat(w))).tolist(), dtype=float)\n"
    ),
    "quaternion": (
        "from sympy.algebras.quaternion import Quaternion\n\ndef exp_so3(w):\n"
        "    t = float(np.linalg.norm(w))\n"
        "    q = Quaternion.from_axis_angle(tuple(w / t), t)\n"
        "    return np.array(q.to_rotation_matrix(), dtype=float)\n"
    ),
}


def test_the_shortcut_checks_of_the_helpers_still_fail_blocked_routines(kernel: Kernel) -> None:
    """The notebook's grading helpers in the sandbox: a call of SymPy's Matrix.exp still fails
    their check with their own message (the tripwire replaces the attribute on MatrixBase);
    mpmath and Quaternion calls fail with the startup file's RuntimeError."""
    hat = (
        "def hat(w):\n    x, y, z = np.asarray(w, dtype=float)\n"
        "    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])\n"
    )
    out, error = kernel.run("import numpy as np\nfrom grading import CheckError, check\n" + hat)
    assert error is None, out
    messages = {}
    for name, code in SHORTCUT_ANSWERS.items():
        out, error = kernel.run(
            code + "\ntry:\n"
            "    check('exp_so3', 'r', exp_so3, [[0.3, -0.2, 0.5]], [np.eye(3)], atol=1e-9)\n"
            "except CheckError as failure:\n"
            "    print(' '.join(str(failure).split()))\n"
        )
        assert error is None, out
        messages[name] = out
    assert messages["sympy"].startswith("exp_so3 calls SymPy's Matrix.exp: ")
    assert messages["sympy_bound"].startswith("exp_so3 calls SymPy's Matrix.exp: ")
    for name, label in (("mpmath", "mpmath's expm"), ("quaternion", "SymPy's Quaternion")):
        assert f"raised RuntimeError: {label} is not available while grading" in messages[name]
    # The tripwires put back what they replaced: the startup file's replacement.
    out, error = kernel.run("import sympy\nsympy.Matrix([[0, -1], [1, 0]]).exp()")
    assert error == "RuntimeError"


# A fresh import of SymPy or mpmath in the shared kernel: what it imported of them is forgotten.
FORGET = """import sys
for name in [m for m in sys.modules if m.partition(".")[0] in ("sympy", "mpmath")]:
    del sys.modules[name]
"""
# Which of the two libraries are imported, and what their blocked routines do now.
BLOCK_PROBE = """def _block_probe():
    import sys
    def said(call):
        try:
            call()
        except RuntimeError as error:
            return str(error).split(" is not available while grading")[0]
        return "WORKS"
    loaded = [m for m in ("mpmath", "sympy") if m in sys.modules]
    found = []
    if "mpmath" in loaded:
        mpmath = sys.modules["mpmath"]
        found += [said(lambda: mpmath.expm(mpmath.eye(2))), said(lambda: mpmath.fp.logm([[1]]))]
    if "sympy" in loaded:
        sympy = sys.modules["sympy"]
        found += [said(lambda: sympy.Matrix([[0, 1], [1, 0]]).exp()), said(sympy.Quaternion)]
    print(loaded, found)
"""
MPMATH_BLOCKED = ["mpmath's expm", "mpmath's logm"]
BOTH_BLOCKED = [*MPMATH_BLOCKED, "SymPy's Matrix.exp", "SymPy's Quaternion"]
# How a cell may import them first: (the way, whether the kernel forgets them first, the cell,
# what is imported then, what the blocked routines say).
LATE_IMPORTS = [
    ("import mpmath", True, "import mpmath", ["mpmath"], MPMATH_BLOCKED),
    # after mpmath alone, SymPy (which imports mpmath) in a later cell
    ("from sympy import", False, "from sympy import Matrix", ["mpmath", "sympy"], BOTH_BLOCKED),
    (
        "importlib, then a reload",
        True,
        "import importlib\nmpmath = importlib.import_module('mpmath')\nimportlib.reload(mpmath)",
        ["mpmath"],
        MPMATH_BLOCKED,
    ),
    (
        "another module, which imports a module of the package",
        True,
        "import importlib\nopen('uses_sympy.py', 'w').write('from sympy.matrices.matrixbase "
        "import MatrixBase\\n')\nimportlib.invalidate_caches()\nimport uses_sympy",
        ["mpmath", "sympy"],
        BOTH_BLOCKED,
    ),
]


def test_sympy_and_mpmath_are_blocked_however_a_later_cell_imports_them(kernel: Kernel) -> None:
    """The startup file blocks SymPy and mpmath when a cell first imports them, whichever way:
    an import statement of the package, importlib (and a reload), another module importing one
    of the package's modules; mpmath alone first, SymPy in a later cell. (Each after the
    kernel forgot them, so that the import is a fresh one; the first import in a fresh kernel:
    test_startup_file_blocks_sympy_and_mpmath_matrix_functions.)"""
    assert kernel.run(BLOCK_PROBE) == ("", None)
    for way, forget, code, loaded, blocked in LATE_IMPORTS:
        if forget:
            assert kernel.run(FORGET + "_block_probe()") == ("[] []\n", None), way
        out, error = kernel.run(code)
        assert error is None, (way, out)
        assert kernel.run("_block_probe()") == (f"{loaded} {blocked}\n", None), way


def test_the_import_hook_cannot_be_bypassed_and_graded_calls_may_import(kernel: Kernel) -> None:
    """With the startup file's finder taken off sys.meta_path, a fresh import of mpmath (or
    SymPy) is refused, by an import statement as by importlib: no unblocked copy through the
    import system. A student function that imports mpmath itself, in a graded call, is not
    taken for a shortcut by the helpers' profile hook (the import runs without it), and the
    library is blocked afterwards."""
    out, error = kernel.run(
        FORGET + "import importlib\n"
        "finder = sys.meta_path.pop(0)\n"
        "try:\n"
        "    for attempt in ('import mpmath', 'importlib.import_module(\\'sympy\\')'):\n"
        "        try:\n"
        "            exec(attempt)\n"
        "            print('imported')\n"
        "        except ImportError as error:\n"
        "            print(error)\n"
        "finally:\n"
        "    sys.meta_path.insert(0, finder)\n"
        "print(sorted(m for m in sys.modules if m.partition('.')[0] in ('sympy', 'mpmath')))\n"
    )
    assert error is None, out
    hook = "can be imported only through the grading sandbox's import hook (first on sys.meta_path)"
    assert out.splitlines() == [f"mpmath {hook}", f"sympy {hook}", "[]"]
    out, error = kernel.run(
        BLOCK_PROBE + FORGET + "import numpy as np\nfrom grading import check\n"
        "def exp_so3(w):\n    import mpmath\n    return np.eye(3)\n"
        "check('exp_so3', 'at zero', exp_so3, [[0.0, 0.0, 0.0]], [np.eye(3)], atol=1e-12)\n"
        "print(sys.getprofile())\n_block_probe()"
    )
    assert error is None, out
    assert out.splitlines() == [
        "exp_so3: at zero: all 1 inputs pass.",
        "None",
        f"['mpmath'] {MPMATH_BLOCKED}",
    ]


def test_the_test_helpers_and_the_inputs_are_read_only_in_the_sandbox(kernel: Kernel) -> None:
    """grading.py (and the inputs file, when there is one) are mounted read-only over the
    scratch copy: the kernel imports them, and cannot change or replace them."""
    out, error = kernel.run(
        "import grading, os\n"
        "print(grading.__file__ == os.path.join(os.getcwd(), 'grading.py'))\n"
        "for attempt in (lambda: open('grading.py', 'a').write('x'),\n"
        "                lambda: os.remove('grading.py'),\n"
        "                lambda: os.rename('data.txt', 'grading.py')):\n"
        "    try:\n"
        "        attempt()\n"
        "        print('changed')\n"
        "    except OSError as problem:\n"
        "        print('refused', type(problem).__name__)\n"
    )
    assert error is None, out
    lines = out.split("\n")
    assert lines[0] == "True" and "changed" not in out and out.count("refused") == 3, out


# Other versions of the libraries, for the startup file: an mpmath whose matrix functions lack
# logm, a SymPy without its matrices (which imports the real mpmath).
CHANGED_LIBRARIES = {
    "mpmath/__init__.py": "from .matrices import calculus\nmp = fp = iv = calculus\n",
    "mpmath/matrices/__init__.py": "",
    "mpmath/matrices/calculus.py": "class MatrixCalculusMethods:\n    def expm(self, A):\n"
    "        return A\n",
    "sympy/__init__.py": "import mpmath\n",
}


def test_startup_file_stops_the_kernel_when_it_cannot_block(tmp_path: Path) -> None:
    """A library without one of the routines (a changed version): the startup file ends the
    process (status 3) instead of letting a kernel run without the block, when the library
    was imported before it ran as when a later import brings it (mpmath without logm, SymPy
    without its matrices)."""
    script = SANDBOX / "kernel_startup.py"
    startup = f"exec(compile(open({str(script)!r}).read(), 'kernel_startup.py', 'exec'), {{}})\n"
    for name, text in CHANGED_LIBRARIES.items():
        (tmp_path / "changed" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "changed" / name).write_text(text)
    (tmp_path / "changed" / "sympy").rename(tmp_path / "sympy")  # beside the real mpmath
    imported_before = (
        "from mpmath.matrices.calculus import MatrixCalculusMethods\n"
        "del MatrixCalculusMethods.logm\n" + startup
    )
    cases = {
        "imported before": (imported_before, "kernel_startup.py failed: KeyError('logm')"),
        "mpmath later": (
            startup + f"import sys\nsys.path.insert(0, {str(tmp_path / 'changed')!r})\n"
            "import mpmath\n",
            "kernel_startup.py failed to block mpmath: KeyError('logm')",
        ),
        "sympy later": (
            startup + f"import sys\nsys.path.insert(0, {str(tmp_path)!r})\nimport sympy\n",
            'kernel_startup.py failed to block sympy: ModuleNotFoundError("No module named '
            "'sympy.matrices'\")",
        ),
    }
    for case, (code, said) in cases.items():
        result = subprocess.run(
            [sys.executable, "-c", code + "print('still running')\n"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 3, (case, result.stderr)
        assert "still running" not in result.stdout, case
        assert said in result.stderr, (case, result.stderr)
    unchanged = subprocess.run(
        [
            sys.executable,
            "-c",
            imported_before.replace("del MatrixCalculusMethods.logm\n", "")
            + "print('still running')\n",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (unchanged.returncode, unchanged.stdout) == (0, "still running\n")


def test_cpu_limit_ends_an_infinite_loop(limited: Kernel) -> None:
    """The kernel of the small limits (the last test to use it): an endless loop is ended at
    its RLIMIT_CPU (GRADER_SANDBOX_CPU_SECONDS, 6 s of CPU time in all, the earlier probes
    included: about 2 s, the kernel's start with them), and its cgroups are removed with it."""
    pid = kernel_host_pid(limited)
    launcher = limited.launcher
    memory, pids = _cgroup_dir(pid, "memory"), _cgroup_dir(pid, "pids")
    assert memory.exists() and pids.exists()
    ticks = os.sysconf("SC_CLK_TCK")
    used = sum(map(int, Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13]))
    limit = int(LIMITED_ENV["GRADER_SANDBOX_CPU_SECONDS"])
    assert used / ticks < limit - 2, used / ticks  # the loop, not the earlier probes, meets it
    with pytest.raises(DeadKernelError):
        limited.run("while True:\n    pass")
    # SIGXCPU at the soft limit (128 + 24) or SIGKILL at the hard one (128 + 9).
    assert launcher.wait(timeout=30) in {152, 137}
    assert not Path(f"/proc/{pid}").exists()
    assert wait_until(lambda: not memory.exists() and not pids.exists())
