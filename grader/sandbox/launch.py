"""Start an IPython kernel for a student submission inside a bubblewrap sandbox.

Called by jupyter_client through the kernel spec ``kernels/grader-sandbox/kernel.json`` as
``python launch.py -f {connection_file} [extra kernel arguments]``, with the kernel's working
directory (the student's submission folder) as the current directory. The kernel then runs as

    [a mount namespace of the launcher's own: one size- and inode-limited tmpfs, the scratch]
    bwrap <namespaces, read-only /usr + Python; from the scratch: the working folder's copy,
           /tmp, /dev/shm, the ipc dir>
      [setpriv <unprivileged uid> bwrap --unshare-user --disable-userns]   # as root only
      prlimit <limits> python -m ipykernel_launcher -f <conn>

What the kernel gets (see README.md for what this does and does not guarantee):

- its own network, pid, ipc and uts namespaces (no network at all, only its own processes);
- read-only ``/usr``, the virtual environment (``sys.prefix``) and the base interpreter
  (``sys.base_prefix``); nothing else of the host's files;
- one *scratch* file system for everything it can write (its working folder's copy, ``/tmp``,
  ``/dev/shm``, its ipc sockets): a tmpfs with a total size and a number of files
  (``GRADER_SANDBOX_SCRATCH_BYTES``, ``GRADER_SANDBOX_SCRATCH_FILES``), mounted in a mount
  namespace of the launcher's own, so the host's disk never holds what the kernel writes and
  the scratch vanishes with the launcher, even when it is killed;
- the packages of ``HIDDEN_PACKAGES`` (SciPy) and ``UNUSED_PACKAGES`` (debugpy) covered by
  read-only stubs: importing them raises ImportError, whichever copy (virtual environment,
  base interpreter, /usr) is on the path;
- ``kernel_startup.py``, run before any cell: once the kernel imports them, SymPy's
  Matrix.exp/log and Quaternion and mpmath's matrix functions (expm, logm...) raise
  RuntimeError (SymPy and mpmath cannot be hidden: the exercise uses SymPy's matrix algebra);
- a copy of its working directory in the scratch, bound read-write at the original path; the
  original folder is never written; the files of ``READONLY_FILES`` in it (the course's test
  helpers ``grading.py`` and the inputs of the graded tests) are mounted read-only;
- the ZMQ ``ipc`` sockets of its own connection file and nothing else of the runtime directory
  (the client reaches them through ``/proc/<launcher pid>/root``);
- a cap on what it writes to its standard output and error (``GRADER_SANDBOX_LOG_BYTES``),
  which the launcher passes on to the grading process's log, and a wall-clock limit
  (``GRADER_SANDBOX_WALL_SECONDS``), after which the launcher ends it;
- rlimits (``prlimit``): CPU seconds, address space, processes, file size, open files, no core;
- a cap on the output one cell sends (``kernel_startup.py``; ``GRADER_SANDBOX_OUTPUT_CHARS``):
  what is beyond it is dropped in the kernel, before it is sent to the grading process;
- a memory + pids cgroup of its own (v2, or v1), bounding all its processes together;
- a seccomp filter (``seccomp_filter.py``, compiled by ``/usr/bin/python3`` with Debian's
  ``python3-seccomp``; the kernel does not start without it): no ptrace, mounts, namespaces,
  keyrings, BPF, io_uring, module loading, sockets other than AF_UNIX and AF_NETLINK...

Tunable through the environment of the grading process (defaults in brackets):
``GRADER_SANDBOX_CPU_SECONDS`` [120], ``GRADER_SANDBOX_MEMORY_BYTES`` [2 GiB],
``GRADER_SANDBOX_NPROC`` [64], ``GRADER_SANDBOX_FSIZE_BYTES`` [128 MiB],
``GRADER_SANDBOX_SCRATCH_BYTES`` [512 MiB] and ``GRADER_SANDBOX_SCRATCH_FILES`` [10000] (all
that the kernel can write, together), ``GRADER_SANDBOX_COPY_MAX_BYTES`` [256 MiB],
``GRADER_SANDBOX_LOG_BYTES`` [1 MiB], ``GRADER_SANDBOX_WALL_SECONDS`` [1200],
``GRADER_SANDBOX_OUTPUT_CHARS`` [1000000] (characters of output per cell),
``GRADER_SANDBOX_UID`` (only when run as root; default 2000000000 + pid of this launcher),
``GRADER_SANDBOX_HIDE`` [scipy] (comma-separated import names; empty hides none of them),
``GRADER_SANDBOX_READONLY`` [grading.py,grading-inputs.npz] (comma-separated file names),
``GRADER_SANDBOX_TOTAL_MEMORY_BYTES`` [= GRADER_SANDBOX_MEMORY_BYTES] and
``GRADER_SANDBOX_PIDS`` [NPROC + 8] (the kernel's cgroup), ``GRADER_SANDBOX_CGROUP`` [auto]
(``auto``: a cgroup when the machine allows one, ``required``, ``off``). Of the grading
process's other settings, only those of ``PASSED_SETTINGS`` reach the kernel
(``SO3_CALL_TIME_LIMIT``, the CPU time per call of a student function, read by ``grading.py``).

When the kernel reaches one of these bounds (scratch full, output to its standard streams cut,
wall-clock limit), the launcher says so on stderr and in ``<connection file>.sandbox`` (JSON,
``{"findings": [{"kind": ..., "text": ...}], ...}``), which the grading process
(``grader/preprocessors.py``, ``SafeExecute``) reads into the submission's report.

Only the standard library is used: this runs in the grading process's interpreter (the filter
is compiled in a separate process, by the system interpreter).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import select
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
PORT_NAMES = ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")
TMP_PREFIX = "grader-sandbox-"
GIB = 1024**3
MIB = 1024**2
# Import names of the packages the kernel must not import (the exercise forbids SciPy). Every
# copy that the kernel could reach (the virtual environment, the base interpreter, Debian's and
# /usr/local's dist-packages) is covered by a read-only stub; GRADER_SANDBOX_HIDE overrides it.
HIDDEN_PACKAGES = ("scipy",)
# Hidden the same way, whatever GRADER_SANDBOX_HIDE says: what the kernel would import at every
# start without using it, ipykernel's debugger (debugpy, about 0.1 s of CPU time; kernel.json
# turns the debugger off). With it, breakpoint() did nothing: PYTHONBREAKPOINT=0 keeps it so.
UNUSED_PACKAGES = ("debugpy",)
# Files of the working directory that the kernel may read but not change: the test helpers
# released beside every notebook and the inputs the grader writes for the graded tests.
READONLY_FILES = ("grading.py", "grading-inputs.npz")
# Settings of the grading process passed on, as they are, into the kernel's (otherwise cleared)
# environment: the CPU time per call of a student function (read by grading.py).
PASSED_SETTINGS = ("SO3_CALL_TIME_LIMIT",)
CGROUP_ROOT = Path("/sys/fs/cgroup")
CGROUP_MODES = ("auto", "required", "off")
# bubblewrap's own processes (two per bwrap: the one outside and the namespace's init), setpriv.
CGROUP_EXTRA_PIDS = 8
# The seccomp filter is compiled by libseccomp's Python bindings, which Debian packages for its
# own interpreter only (python3-seccomp).
SECCOMP_PYTHON = "/usr/bin/python3"
SECCOMP_SCRIPT = Path(__file__).resolve().parent / "seccomp_filter.py"
# Run by the kernel before any cell (IPython's exec_files): SymPy's Matrix.exp/log, its
# Quaternion and mpmath's matrix functions raise RuntimeError for the kernel's whole life.
# Mounted read-only at a neutral path (the repository is not visible in the sandbox).
STARTUP_SCRIPT = Path(__file__).resolve().parent / "kernel_startup.py"
STARTUP_PATH = "/opt/grader-sandbox/kernel_startup.py"
HIDDEN_STUB = (
    "raise ImportError({name!r} + ' is not available in the grading sandbox', name={name!r})\n"
)
# Linux: unshare(2) and mount(2) flags.
CLONE_NEWNS = 0x00020000
CLONE_NEWUSER = 0x10000000
MS_NOSUID = 0x2
MS_NODEV = 0x4
MS_REC = 0x4000
MS_PRIVATE = 1 << 18
MNT_DETACH = 0x2
# How often the launcher looks at the scratch's use and the clock while the kernel runs.
WATCH_SECONDS = 0.25
# The scratch counts as full below this many free bytes (tmpfs allocates whole pages).
FULL_MARGIN_BYTES = MIB
# Read from the kernel's standard output and error at a time.
READ_BYTES = 1 << 20


class SandboxError(RuntimeError):
    """The sandbox cannot be set up as asked; the message says what was expected."""


def _int_env(name: str, default: int) -> int:
    """Read a positive integer setting from the environment."""
    raw = os.environ.get(name)
    if raw is None or raw == "":
        return default
    try:
        value = int(raw)
    except ValueError as err:
        raise SandboxError(f"{name} must be a positive integer, got {raw!r}") from err
    if value <= 0:
        raise SandboxError(f"{name} must be a positive integer, got {raw!r}")
    return value


def limits_from_env() -> dict[str, int]:
    """The rlimits and sizes of one sandbox, from the ``GRADER_SANDBOX_*`` variables."""
    limits = {
        "cpu": _int_env("GRADER_SANDBOX_CPU_SECONDS", 120),
        "as": _int_env("GRADER_SANDBOX_MEMORY_BYTES", 2 * GIB),
        "nproc": _int_env("GRADER_SANDBOX_NPROC", 64),
        "fsize": _int_env("GRADER_SANDBOX_FSIZE_BYTES", 128 * MIB),
        # Everything the kernel can write (its working folder's copy, /tmp, /dev/shm, its ipc
        # sockets) is in one tmpfs of this size and number of files (inodes).
        "scratch": _int_env("GRADER_SANDBOX_SCRATCH_BYTES", 512 * MIB),
        "scratch_files": _int_env("GRADER_SANDBOX_SCRATCH_FILES", 10_000),
        "copy_max": _int_env("GRADER_SANDBOX_COPY_MAX_BYTES", 256 * MIB),
        "output": _int_env("GRADER_SANDBOX_OUTPUT_CHARS", 1_000_000),
        # What the kernel writes to its standard output and error (not the notebook's outputs)
        # that the launcher passes on to the grading process's log; the rest is dropped.
        "log": _int_env("GRADER_SANDBOX_LOG_BYTES", MIB),
        "wall": _int_env("GRADER_SANDBOX_WALL_SECONDS", 1200),
    }
    # The whole kernel (all its processes, the pages it writes to the scratch) in one cgroup,
    # when possible.
    limits["total"] = _int_env("GRADER_SANDBOX_TOTAL_MEMORY_BYTES", limits["as"])
    limits["pids"] = _int_env("GRADER_SANDBOX_PIDS", limits["nproc"] + CGROUP_EXTRA_PIDS)
    return limits


def hidden_from_env() -> tuple[str, ...]:
    """Import names to hide: ``GRADER_SANDBOX_HIDE`` (comma separated; empty hides nothing), or
    ``HIDDEN_PACKAGES`` when it is not set."""
    raw = os.environ.get("GRADER_SANDBOX_HIDE")
    if raw is None:
        return HIDDEN_PACKAGES
    names = tuple(name.strip() for name in raw.split(",") if name.strip())
    for name in names:
        if not name.isidentifier():
            raise SandboxError(
                f"GRADER_SANDBOX_HIDE must list top-level import names, got {name!r}"
            )
    return names


def readonly_from_env() -> tuple[str, ...]:
    """File names of the working directory mounted read-only: ``GRADER_SANDBOX_READONLY``
    (comma separated), or ``READONLY_FILES`` when it is not set."""
    raw = os.environ.get("GRADER_SANDBOX_READONLY")
    if raw is None:
        return READONLY_FILES
    names = tuple(name.strip() for name in raw.split(",") if name.strip())
    for name in names:
        if "/" in name or name in (".", ".."):
            raise SandboxError(f"GRADER_SANDBOX_READONLY must list file names, got {name!r}")
    return names


def package_dirs() -> list[Path]:
    """Folders of installed Python packages that the kernel's file system view contains."""
    roots = [Path(sys.prefix), Path(sys.base_prefix), Path("/usr"), Path("/usr/local")]
    found: list[Path] = []
    for root in roots:
        for pattern in ("lib/python3*/site-packages", "lib/python3*/dist-packages"):
            found += sorted(root.glob(pattern))
        found += sorted(root.glob("lib/python3/dist-packages"))
    unique: list[Path] = []
    for folder in found:
        if folder.is_dir() and folder.resolve() not in unique:
            unique.append(folder.resolve())
    return unique


def hidden_paths(names: tuple[str, ...], dirs: list[Path]) -> list[Path]:
    """The installed files of ``names`` in ``dirs``: the package or module itself, its
    ``.libs`` folder of bundled shared libraries and its ``dist-info`` / ``egg-info``."""
    paths: list[Path] = []
    for folder in dirs:
        for entry in sorted(folder.iterdir()):
            for name in names:
                base = entry.name
                if (
                    base == name
                    or base.startswith(name + ".")
                    or (base.startswith(name + "-") and base.endswith((".dist-info", ".egg-info")))
                ):
                    paths.append(entry)
    return paths


def seccomp_program(python: str = SECCOMP_PYTHON) -> int:
    """A file descriptor (memfd, at offset 0) holding the kernel's seccomp filter as BPF, for
    bubblewrap's ``--seccomp FD``; fails when the filter cannot be compiled."""
    fd = os.memfd_create("grader-sandbox-seccomp", 0)
    try:
        result = subprocess.run(
            [python, "-I", str(SECCOMP_SCRIPT)],
            stdout=fd,
            stderr=subprocess.PIPE,
            text=True,
            timeout=60,
            check=False,
        )
    except OSError as err:
        os.close(fd)
        raise SandboxError(
            f"cannot run {python} to compile the seccomp filter ({err}); expected Debian's "
            "python3 with python3-seccomp (`make debs`)"
        ) from err
    size = os.lseek(fd, 0, os.SEEK_END)
    if result.returncode != 0 or size == 0 or size % 8:
        os.close(fd)
        if "No module named 'seccomp'" in result.stderr:
            raise SandboxError(
                f"libseccomp's Python bindings are missing for {python}: install the Debian "
                "package python3-seccomp (`make debs`); the kernel does not run without its "
                "seccomp filter"
            )
        raise SandboxError(
            f"compiling the seccomp filter with {python} failed (status {result.returncode}, "
            f"{size} bytes): {result.stderr.strip()[-500:]}"
        )
    os.lseek(fd, 0, os.SEEK_SET)
    return fd


def _tool(name: str) -> str:
    """Absolute path of a host tool that must also be visible inside the sandbox (under /usr)."""
    path = shutil.which(name, path="/usr/bin:/usr/sbin:/bin:/sbin")
    if path is None:
        hint = "run `make debs` (Debian package bubblewrap)" if name == "bwrap" else "util-linux"
        raise SandboxError(f"`{name}` not found: {hint}")
    return path


def _is_within(path: Path, parent: Path) -> bool:
    """True when ``path`` equals ``parent`` or lies below it."""
    return path == parent or parent in path.parents


def check_workdir(workdir: Path) -> None:
    """Refuse working directories whose copy would hand the kernel more than one submission."""
    protected = [REPO_ROOT, REPO_ROOT / "grader", Path(sys.prefix), Path(sys.base_prefix)]
    home = os.environ.get("HOME")
    if home:
        protected.append(Path(home))
    for path in protected:
        if _is_within(path.resolve(), workdir):
            raise SandboxError(
                f"refusing to sandbox working directory {workdir}: it contains {path}; run the "
                "kernel in the folder of one submission (nbgrader does: submitted/<student>/<id>)"
            )
    if _is_within(workdir, REPO_ROOT / "solutions"):
        raise SandboxError(f"refusing to sandbox working directory {workdir} inside solutions/")


def _tree_size(root: Path, limit: int) -> int:
    """Total size of the regular files below ``root``, failing once it exceeds ``limit``."""
    total = 0
    for dirpath, _dirnames, filenames in os.walk(root):
        for name in filenames:
            st = os.lstat(os.path.join(dirpath, name))
            if stat.S_ISREG(st.st_mode):
                total += st.st_size
                if total > limit:
                    raise SandboxError(
                        f"working directory {root} holds more than {limit} bytes; expected one "
                        "submission (raise GRADER_SANDBOX_COPY_MAX_BYTES if that is right)"
                    )
    return total


def _only_plain_files(directory: str, names: list[str]) -> list[str]:
    """copytree filter: skip fifos, sockets and devices (copying a fifo would block)."""
    skipped = []
    for name in names:
        mode = os.lstat(os.path.join(directory, name)).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode)):
            skipped.append(name)
    return skipped


def _chown_tree(root: Path, uid: int, gid: int) -> None:
    """``chown -R`` without following symbolic links."""
    os.lchown(root, uid, gid)
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            os.lchown(os.path.join(dirpath, name), uid, gid)


def _own_cgroups(proc_cgroup: str) -> dict[str, str]:
    """``/proc/self/cgroup`` as {controller: path}; the cgroup v2 entry is under ``""``."""
    own: dict[str, str] = {}
    for line in proc_cgroup.splitlines():
        _hid, controllers, path = line.split(":", 2)
        for controller in controllers.split(","):
            own[controller] = path
    return own


def _has_controllers(folder: Path, needed: tuple[str, ...]) -> bool:
    try:
        return set(needed) <= set((folder / "cgroup.subtree_control").read_text().split())
    except OSError:
        return False


def cgroup_parents(root: Path, proc_cgroup: str) -> tuple[str, list[Path]] | str:
    """Where this launcher can make the kernel's cgroups: ("v2", [parent]) or ("v1", [memory
    parent, pids parent]); otherwise a sentence saying why not. cgroup v2: the nearest ancestor
    of this process's cgroup (itself included) that hands the memory and pids controllers to
    its children and is writable; v1: this process's own memory and pids cgroups, writable."""
    own = _own_cgroups(proc_cgroup)
    reasons = []
    unified = root if (root / "cgroup.controllers").exists() else root / "unified"
    if "" in own and (unified / "cgroup.controllers").exists():
        folder = unified / own[""].lstrip("/")
        while True:
            if _has_controllers(folder, ("memory", "pids")) and os.access(folder, os.W_OK):
                return "v2", [folder]
            if folder == unified:
                break
            folder = folder.parent
        reasons.append(
            f"cgroup v2 ({unified}): no writable ancestor of {own['']} enables memory and pids "
            "for its children"
        )
    v1 = []
    for controller in ("memory", "pids"):
        folder = root / controller / own.get(controller, "").lstrip("/")
        # (A hierarchy's root cgroup has no pids.max of its own; its children do.)
        if controller in own and (folder / "cgroup.procs").exists() and os.access(folder, os.W_OK):
            v1.append(folder)
        else:
            reasons.append(f"cgroup v1: no writable {controller} hierarchy at {folder}")
    if len(v1) == 2:
        return "v1", v1
    return "; ".join(reasons)


class KernelCgroup:
    """The memory and pids cgroup(s) of one kernel: created with their limits, entered by the
    sandbox's first process before it executes bwrap, removed after the kernel."""

    def __init__(self, version: str, parents: list[Path], name: str, limits: dict[str, int]):
        self.version = version
        self.dirs: list[Path] = []
        try:
            for parent in parents:
                folder = parent / name
                folder.mkdir()
                self.dirs.append(folder)
            if version == "v2":
                (folder / "memory.max").write_text(str(limits["total"]))
                if (folder / "memory.swap.max").exists():
                    (folder / "memory.swap.max").write_text("0")
                (folder / "pids.max").write_text(str(limits["pids"]))
            else:
                memory, pids = self.dirs
                (memory / "memory.limit_in_bytes").write_text(str(limits["total"]))
                if (memory / "memory.memsw.limit_in_bytes").exists():  # swap too, when counted
                    (memory / "memory.memsw.limit_in_bytes").write_text(str(limits["total"]))
                (pids / "pids.max").write_text(str(limits["pids"]))
        except OSError:
            self.remove()
            raise

    def enter(self) -> None:
        """Move the calling process into the cgroup(s) (``preexec_fn`` of the sandbox)."""
        for folder in self.dirs:
            (folder / "cgroup.procs").write_text(str(os.getpid()))

    def remove(self) -> None:
        """Kill what is left in the cgroup(s), then remove them (retrying while they empty)."""
        for folder in reversed(self.dirs):
            for _attempt in range(100):
                try:
                    folder.rmdir()
                    break
                except FileNotFoundError:
                    break
                except OSError:
                    self._kill_all(folder)
                    time.sleep(0.05)
            else:
                print(f"grader sandbox: could not remove cgroup {folder}", file=sys.stderr)
        self.dirs = []

    @staticmethod
    def _kill_all(folder: Path) -> None:
        if (folder / "cgroup.kill").exists():
            (folder / "cgroup.kill").write_text("1")
            return
        for pid in (folder / "cgroup.procs").read_text().split():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass


def make_cgroup(limits: dict[str, int]) -> KernelCgroup | None:
    """The kernel's cgroup, as ``GRADER_SANDBOX_CGROUP`` asks: ``auto`` (default: when the
    machine allows it, else a note on stderr), ``required`` (else an error) or ``off``."""
    mode = os.environ.get("GRADER_SANDBOX_CGROUP") or "auto"
    if mode not in CGROUP_MODES:
        raise SandboxError(f"GRADER_SANDBOX_CGROUP must be one of {CGROUP_MODES}, got {mode!r}")
    if mode == "off":
        return None
    try:
        found = cgroup_parents(CGROUP_ROOT, Path("/proc/self/cgroup").read_text())
    except OSError as err:
        found = f"cannot read /proc/self/cgroup ({err})"
    reason = found if isinstance(found, str) else ""
    if not reason:
        version, parents = found
        for parent in parents:
            _sweep_stale(parent, rmdir=True)
        try:
            return KernelCgroup(version, parents, f"{TMP_PREFIX}{os.getpid()}", limits)
        except OSError as err:
            reason = f"creating a {version} cgroup under {parents[0]} failed: {err}"
    if mode == "required":
        raise SandboxError(f"no cgroup for the kernel (GRADER_SANDBOX_CGROUP=required): {reason}")
    print(
        f"grader sandbox: no cgroup, total memory is bounded by NPROC x address space only "
        f"({reason})",
        file=sys.stderr,
    )
    return None


def _sweep_stale(tmp_root: Path, rmdir: bool = False) -> None:
    """Remove scratch trees left by launchers that were killed before they could clean up."""
    for entry in tmp_root.glob(TMP_PREFIX + "*"):
        try:
            pid = int(entry.name[len(TMP_PREFIX) :].split("-", 1)[0])
        except ValueError:
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            if rmdir:
                with contextlib.suppress(OSError):
                    entry.rmdir()  # a cgroup: only once it is empty
            else:
                shutil.rmtree(entry, ignore_errors=True)
        except PermissionError:
            pass


def read_connection(connection_file: Path) -> dict:
    """The connection info; it must use the ipc transport with an absolute socket prefix."""
    info = json.loads(connection_file.read_text())
    if info.get("transport") != "ipc":
        raise SandboxError(
            f"connection file {connection_file} uses transport {info.get('transport')!r}; the "
            "sandboxed kernel has no network, so expected 'ipc' (c.KernelManager.transport = "
            "'ipc')"
        )
    if not os.path.isabs(info.get("ip", "")):
        raise SandboxError(
            f"ipc socket prefix {info.get('ip')!r} is not an absolute path; expected "
            "c.KernelManager.ip = '/absolute/dir/prefix' (see grader/sandbox/nbgrader_config.py)"
        )
    return info


def _system_binds() -> list[str]:
    """Read-only system directories: /usr, the merged-/usr links, the loader cache."""
    args = ["--ro-bind", "/usr", "/usr"]
    for top in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        host = Path("/") / top
        if host.is_symlink():
            args += ["--symlink", os.readlink(host), str(host)]
        elif host.is_dir():
            args += ["--ro-bind", str(host), str(host)]
    for etc in ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/localtime"):
        args += ["--ro-bind-try", etc, etc]
    return args


def _parent_dirs(dest: str, made: set[str]) -> list[str]:
    """Create the missing parents of a mount point, traversable but not writable (mode 0555;
    bwrap's default, 0700, would lock out the unprivileged kernel)."""
    args: list[str] = []
    for parent in reversed(Path(dest).parents):
        if str(parent) not in made:
            made.add(str(parent))
            args += ["--perms", "0555", "--dir", str(parent)]
    return args


def _bind(kind: str, source: str, dest: str, made: set[str]) -> list[str]:
    """A bind mount (``--bind`` or ``--ro-bind``) whose parents are traversable."""
    return [*_parent_dirs(dest, made), kind, source, dest]


def _python_binds(made: set[str]) -> list[str]:
    """The virtual environment and its base interpreter, read-only, at their own paths; a
    virtual environment reached through a symbolic link gets the link too (one mount, so that
    the stubs over hidden packages cover both paths)."""
    args: list[str] = []
    seen: list[Path] = []
    for prefix in (Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve()):
        if _is_within(prefix, Path("/usr")) or any(_is_within(prefix, s) for s in seen):
            continue
        seen.append(prefix)
        args += _bind("--ro-bind", str(prefix), str(prefix), made)
    if Path(sys.prefix) != Path(sys.prefix).resolve():
        link = str(Path(sys.prefix).resolve())
        args += [*_parent_dirs(sys.prefix, made), "--symlink", link, sys.prefix]
    return args


def make_stubs(stub_root: Path, names: tuple[str, ...]) -> None:
    """Stubs to mount over hidden packages, readable by anyone: per name a package whose
    ``__init__.py`` raises ImportError, plus an empty folder and an empty file."""
    stub_root.mkdir(mode=0o755)
    (stub_root / "empty").mkdir(mode=0o555)
    (stub_root / "empty-file").write_text("")
    for name in names:
        package = stub_root / "packages" / name
        package.mkdir(parents=True, mode=0o755)
        (package / "__init__.py").write_text(HIDDEN_STUB.format(name=name))
        (stub_root / "modules").mkdir(mode=0o755, exist_ok=True)
        (stub_root / "modules" / f"{name}.py").write_text(HIDDEN_STUB.format(name=name))
    for path in stub_root.rglob("*"):
        path.chmod(0o555 if path.is_dir() else 0o444)
    stub_root.chmod(0o555)


def _hide_binds(hidden: Sequence[Path], names: tuple[str, ...], stub_root: Path) -> list[str]:
    """Read-only stubs over the hidden packages: the package folder (or module file) becomes
    one that raises ImportError, everything else of it an empty folder or file."""
    args: list[str] = []
    for path in hidden:
        if path.name in names and path.is_dir():
            source = stub_root / "packages" / path.name
        elif path.is_dir():
            source = stub_root / "empty"
        elif path.name.split(".")[0] in names and path.suffix in (".py", ".so", ".pyc"):
            source = stub_root / "modules" / f"{path.name.split('.')[0]}.py"
        else:
            source = stub_root / "empty-file"
        args += ["--ro-bind", str(source), str(path)]
    return args


def build_command(
    *,
    bwrap: str,
    info: dict,
    connection_name: str,
    ipc_host_dir: Path,
    workdir: Path,
    work_copy: Path,
    tmp_dir: Path,
    shm_dir: Path,
    limits: dict[str, int],
    uid: int | None,
    extra: list[str],
    hidden: Sequence[Path] = (),
    hidden_names: tuple[str, ...] = (),
    stub_root: Path | None = None,
    seccomp_fd: int | None = None,
    readonly: Sequence[str] = (),
) -> list[str]:
    """The full bwrap command line; ``uid`` is set when the launcher runs as root;
    ``seccomp_fd`` (inherited by bwrap) holds the seccomp filter of the kernel. ``ipc_host_dir``,
    ``work_copy``, ``tmp_dir`` and ``shm_dir`` are the folders of the scratch that become the
    kernel's writable places."""
    seccomp = [] if seccomp_fd is None else ["--seccomp", str(seccomp_fd)]
    ipc_dir = os.path.dirname(info["ip"])
    cmd = [bwrap, "--unshare-net", "--unshare-pid", "--unshare-ipc", "--unshare-uts"]
    cmd += ["--unshare-cgroup-try", "--hostname", "grader-sandbox"]
    if uid is None:
        # Unprivileged: bwrap makes a user namespace; forbid the kernel nesting further ones.
        cmd += ["--unshare-user", "--disable-userns", *seccomp]
    cmd += ["--die-with-parent", "--new-session"]
    cmd += _system_binds()
    cmd += ["--proc", "/proc", "--dev", "/dev"]
    # Every writable place is a folder of the one scratch tmpfs (its size and number of files
    # bound them together).
    cmd += ["--bind", str(tmp_dir), "/tmp", "--bind", str(shm_dir), "/dev/shm"]
    # After /tmp, so that a virtual environment under /tmp stays visible.
    made = {"/", "/usr", "/proc", "/dev", "/tmp"}
    cmd += _python_binds(made)
    if hidden:
        cmd += _hide_binds(hidden, hidden_names, stub_root)
    cmd += _bind("--ro-bind", str(STARTUP_SCRIPT), STARTUP_PATH, made)
    cmd += _bind("--bind", str(ipc_host_dir), ipc_dir, made)
    cmd += _bind("--bind", str(work_copy), str(workdir), made)
    for name in readonly:
        if (work_copy / name).is_file() and not (work_copy / name).is_symlink():
            cmd += ["--ro-bind", str(work_copy / name), str(workdir / name)]
    # The root tmpfs that holds the mount points and bwrap's /dev tmpfs (writable by an
    # unprivileged kernel otherwise, and unbounded): read-only. Not recursive: the scratch's
    # folders mounted on them stay writable.
    cmd += ["--remount-ro", "/dev", "--remount-ro", "/", "--chdir", str(workdir)]
    env = {
        "PATH": f"{sys.prefix}/bin:/usr/local/bin:/usr/bin:/bin",
        "HOME": "/tmp",
        "USER": "student",
        "LOGNAME": "student",
        "LANG": "C.UTF-8",
        "MPLBACKEND": "Agg",
        "MPLCONFIGDIR": "/tmp/matplotlib",
        "PYTHONNOUSERSITE": "1",
        "PYTHONDONTWRITEBYTECODE": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "MALLOC_ARENA_MAX": "2",
        # breakpoint() does nothing, as with ipykernel's debugger (UNUSED_PACKAGES).
        "PYTHONBREAKPOINT": "0",
        # ipykernel's pipe for the output of forked children is a TCP socket, which the seccomp
        # filter forbids; it says so at every start.
        "PYTHONWARNINGS": "ignore:Couldn't bind IOPub Pipe",
        # The kernel's parent is the namespace's init (pid 1): no parent polling, no banner.
        "JPY_PARENT_PID": "1",
        # Read by kernel_startup.py: characters of output one cell may send.
        "GRADER_SANDBOX_OUTPUT_CHARS": str(limits["output"]),
    }
    # Read by the course's test helpers (grader/kernel/grading.py): the CPU time one call of a
    # student function may take, when the grading process sets one (grader/nbgrader_config.py).
    for name in PASSED_SETTINGS:
        if os.environ.get(name):
            env[name] = os.environ[name]
    cmd.append("--clearenv")
    for key, value in env.items():
        cmd += ["--setenv", key, value]
    cmd.append("--")
    if uid is not None:
        # Root: bwrap ran privileged (it can read a Python under /root). Drop to the kernel's
        # own uid, then a second, unprivileged bwrap puts it in a user namespace in which no
        # further user namespaces can be made; its view of the files stays the same.
        cmd += [_tool("setpriv"), f"--reuid={uid}", f"--regid={uid}", "--clear-groups"]
        cmd += ["--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--"]
        # The filter goes to this bwrap: it forbids the namespaces that bwrap itself makes.
        cmd += [bwrap, "--unshare-user", "--disable-userns", *seccomp, "--die-with-parent"]
        cmd += ["--dev-bind", "/", "/", "--chdir", str(workdir), "--"]
    cmd += [
        _tool("prlimit"),
        f"--cpu={limits['cpu']}",
        f"--as={limits['as']}",
        f"--nproc={limits['nproc']}",
        f"--fsize={limits['fsize']}",
        "--nofile=1024",
        "--core=0",
        "--",
    ]
    inner_connection = os.path.join(ipc_dir, connection_name)
    cmd += [sys.executable, "-m", "ipykernel_launcher", "-f", inner_connection, *extra]
    cmd.append(f"--IPKernelApp.exec_files={json.dumps([STARTUP_PATH])}")
    return cmd


def _libc(name: str, *args: object) -> None:
    """Call a libc function that returns 0 on success; raise OSError otherwise."""
    libc = ctypes.CDLL(None, use_errno=True)
    if getattr(libc, name)(*args) != 0:
        code = ctypes.get_errno()
        raise OSError(code, f"{name}: {os.strerror(code)}")


def private_mounts() -> None:
    """Give this process a mount namespace of its own, private to it: what it mounts there the
    host never sees, and it goes when this process and its children have ended (also when they
    are killed). An ordinary user needs a user namespace for that (mapping its uid and gid to
    themselves); root does not."""
    try:
        if os.geteuid() == 0:
            _libc("unshare", CLONE_NEWNS)
        else:
            uid, gid = os.geteuid(), os.getegid()
            _libc("unshare", CLONE_NEWUSER | CLONE_NEWNS)
            Path("/proc/self/setgroups").write_text("deny")
            Path("/proc/self/uid_map").write_text(f"{uid} {uid} 1\n")
            Path("/proc/self/gid_map").write_text(f"{gid} {gid} 1\n")
        _libc("mount", b"none", b"/", None, MS_REC | MS_PRIVATE, None)
    except OSError as err:
        raise SandboxError(
            f"cannot make a private mount namespace for the sandbox's scratch ({err}); expected "
            "Linux with (unprivileged) user and mount namespaces"
        ) from err


def mount_scratch(top: Path, limits: dict[str, int]) -> None:
    """Mount the scratch tmpfs at ``top`` (in the private mount namespace): at most
    ``limits["scratch"]`` bytes and ``limits["scratch_files"]`` files and folders in all."""
    options = f"size={limits['scratch']},nr_inodes={limits['scratch_files']},mode=0755"
    try:
        _libc(
            "mount",
            b"grader-sandbox",
            str(top).encode(),
            b"tmpfs",
            MS_NOSUID | MS_NODEV,
            options.encode(),
        )
    except OSError as err:
        raise SandboxError(f"cannot mount the sandbox's scratch tmpfs at {top} ({err})") from err


def unmount_scratch(top: Path) -> None:
    """Detach the scratch tmpfs; its pages are freed once the sandbox's mounts are gone."""
    with contextlib.suppress(OSError):
        _libc("umount2", str(top).encode(), MNT_DETACH)


def _mib(size: int) -> str:
    return f"{size / MIB:g} MiB"


class Watch:
    """What the launcher sees of the kernel while it runs: the scratch's use (full of bytes or
    of files), output dropped from its standard streams, the wall-clock limit. Each finding is
    said on stderr once and written to ``status_path`` (JSON) for the grading process."""

    def __init__(self, scratch: Path, limits: dict[str, int], status_path: Path) -> None:
        self.scratch, self.limits, self.status_path = scratch, limits, status_path
        self.peak_bytes = self.peak_files = 0
        self.dropped = 0
        self.findings: dict[str, str] = {}

    def measure(self) -> None:
        """Look at the scratch's use now; a full scratch is a finding."""
        try:
            st = os.statvfs(self.scratch)
        except OSError:
            return
        used = (st.f_blocks - st.f_bfree) * st.f_frsize
        self.peak_bytes = max(self.peak_bytes, used)
        self.peak_files = max(self.peak_files, st.f_files - st.f_ffree)
        where = "its working folder, /tmp and /dev/shm together"
        if st.f_bfree * st.f_frsize < FULL_MARGIN_BYTES:
            size = _mib(self.limits["scratch"])
            self.found(
                "sandbox_disk_bytes",
                f"the kernel wrote more than its sandbox holds ({size} in all, {where}): "
                "further writes were refused",
            )
        if st.f_ffree == 0:
            files = self.limits["scratch_files"]
            self.found(
                "sandbox_disk_files",
                f"the kernel made more files than its sandbox holds ({files} files and folders "
                f"in all, {where}): further ones were refused",
            )

    def found(self, kind: str, text: str) -> None:
        if kind in self.findings:
            return
        self.findings[kind] = text
        # (on a line of its own: the kernel's last output may have ended without a newline)
        print(f"\ngrader sandbox: {text}", file=sys.stderr, flush=True)
        self.write()

    def write(self) -> None:
        """The findings so far, for the grading process (only when there is one)."""
        if not self.findings:
            return
        record = {
            "findings": [{"kind": k, "text": t} for k, t in self.findings.items()],
            "scratch_bytes": self.limits["scratch"],
            "scratch_files": self.limits["scratch_files"],
            "peak_bytes": self.peak_bytes,
            "peak_files": self.peak_files,
            "log_dropped_bytes": self.dropped,
        }
        part = self.status_path.with_name(self.status_path.name + ".part")
        with contextlib.suppress(OSError):
            part.write_text(json.dumps(record) + "\n")
            part.replace(self.status_path)


def supervise(proc: subprocess.Popen, watch: Watch) -> int:
    """Wait for the sandbox: pass on the first ``limits["log"]`` bytes of what it writes to
    its standard output and error (dropping the rest), look at the scratch every
    WATCH_SECONDS, and end it at the wall-clock limit. Returns its exit status."""
    limits = watch.limits
    outputs = {proc.stdout.fileno(): 1, proc.stderr.fileno(): 2}
    left = limits["log"]
    deadline = time.monotonic() + limits["wall"]
    measured = 0.0
    ended: float | None = None
    while outputs:
        ready, _, _ = select.select(list(outputs), [], [], WATCH_SECONDS)
        for fd in ready:
            data = os.read(fd, READ_BYTES)
            if not data:
                del outputs[fd]
                continue
            kept, left = data[: max(left, 0)], left - len(data)
            with contextlib.suppress(OSError):
                if kept:
                    os.write(outputs[fd], kept)
            if left < 0:
                watch.dropped += len(data) - len(kept)
                watch.found(
                    "sandbox_log",
                    f"the kernel wrote more than {_mib(limits['log'])} to its standard output "
                    "and error (outside the notebook's outputs); the rest was dropped",
                )
        now = time.monotonic()
        if now - measured >= WATCH_SECONDS:
            measured = now
            watch.measure()
        if now > deadline and proc.poll() is None:
            watch.found(
                "sandbox_wall_time",
                f"the kernel ran longer than the sandbox's wall-clock limit "
                f"({limits['wall']} s) and was ended",
            )
            proc.kill()  # bwrap: --die-with-parent ends the rest, the cgroup what is left
        if ended is None and proc.poll() is not None:
            ended = now
        if ended is not None and now - ended > 5:
            break  # a process that escaped the namespace's end holds the pipes: stop reading
    for stream in (proc.stdout, proc.stderr):
        stream.close()
    status = proc.wait()
    return status if status >= 0 else 128 - status


def _end_with_parent() -> None:
    """Get SIGTERM when the grading process dies (Linux ``PR_SET_PDEATHSIG``), so that an
    interrupted or killed grading run leaves no kernel behind; exit if it is already gone.

    Gone before this line ran, it left the launcher to init (or a subreaper), which
    ``os.getppid`` alone would take for the parent: jupyter_client names the process that
    launched the kernel in ``JPY_PARENT_PID``, and a named process that is not the parent and
    no longer exists means it died before the launcher got here."""
    parent = os.getppid()
    named = os.environ.get("JPY_PARENT_PID", "")
    if named.isdigit() and int(named) != parent and not _exists(int(named)):
        raise SandboxError("the grading process ended before the kernel started")
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        raise SandboxError("the grading process ended before the kernel started")


def _exists(pid: int) -> bool:
    """A process with this pid exists (signal 0: nothing is sent)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


STOP_SIGNALS = {signal.SIGTERM, signal.SIGHUP}


@contextlib.contextmanager
def _stop_deferred() -> Iterator[None]:
    """SIGTERM and SIGHUP wait (blocked) until the block ends, so that what the block makes (a
    folder, a cgroup, the sandbox's process) is recorded for the clean-up before the signal
    unwinds the launcher."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class Terminated(BaseException):
    """SIGTERM or SIGHUP before the kernel started: clean up and end."""


def run(connection_file: Path, extra: list[str]) -> int:
    """Set up the scratch tree, run the sandboxed kernel, clean up; return its exit status."""
    # From the first line on, SIGTERM (also the grading process's death, _end_with_parent) and
    # SIGHUP end the launcher through its clean-up: before the kernel runs, by unwinding (the
    # cgroup, which the sandbox enters before it runs anything, is emptied and removed); once
    # it runs, by passing the signal on to it and waiting for it. A launcher that died of the
    # signal's default action would leave a started sandbox behind.
    running: list[subprocess.Popen] = []

    def stop(signum: int, _frame: object) -> None:
        if running:
            running[0].send_signal(signum)
        else:
            raise Terminated(signum)

    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, stop)
    try:
        return _run(connection_file, extra, running)
    except Terminated as stopped:
        return 128 + stopped.args[0]


def _run(connection_file: Path, extra: list[str], running: list[subprocess.Popen]) -> int:
    _end_with_parent()
    bwrap = _tool("bwrap")
    limits = limits_from_env()
    hidden_names = tuple(dict.fromkeys(hidden_from_env() + UNUSED_PACKAGES))
    info = read_connection(connection_file)
    workdir = Path.cwd().resolve()
    check_workdir(workdir)
    ipc_dir = Path(os.path.dirname(info["ip"]))
    if _is_within(ipc_dir, workdir) or _is_within(workdir, ipc_dir):
        raise SandboxError(f"ipc socket directory {ipc_dir} overlaps working directory {workdir}")
    _tree_size(workdir, limits["copy_max"])

    uid = None
    if os.geteuid() == 0:
        uid = _int_env("GRADER_SANDBOX_UID", 2_000_000_000 + os.getpid())
    # Before any thread or child: from here on, the scratch this launcher mounts is its own.
    private_mounts()
    seccomp_fd = seccomp_program()

    tmp_root = Path(tempfile.gettempdir())
    _sweep_stale(tmp_root)
    top: Path | None = None
    mounted = False
    links: list[Path] = []
    cgroup = None
    watch: Watch | None = None
    try:
        with _stop_deferred():
            top = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{os.getpid()}-", dir=tmp_root))
        # The scratch: a tmpfs over that (empty, on the host) folder, seen by this launcher and
        # its sandbox only. Everything the kernel can write lives in it.
        mount_scratch(top, limits)
        mounted = True
        watch = Watch(top, limits, connection_file.with_name(connection_file.name + ".sandbox"))
        ipc_host = top / "ipc"
        ipc_host.mkdir(mode=0o700)
        connection_copy = ipc_host / connection_file.name
        shutil.copyfile(connection_file, connection_copy)
        connection_copy.chmod(0o600)
        work_copy = top / "work"
        try:
            shutil.copytree(workdir, work_copy, symlinks=True, ignore=_only_plain_files)
        except OSError as err:
            raise SandboxError(
                f"working directory {workdir} does not fit in the sandbox's scratch "
                f"({_mib(limits['scratch'])}, {limits['scratch_files']} files): {err}"[:500]
                + "; raise GRADER_SANDBOX_SCRATCH_BYTES / GRADER_SANDBOX_SCRATCH_FILES if it "
                "is one submission"
            ) from err
        tmp_dir, shm_dir = top / "tmp", top / "shm"
        for folder in (tmp_dir, shm_dir):
            folder.mkdir()
            folder.chmod(0o1777)
        hidden = hidden_paths(hidden_names, package_dirs())
        stub_root = top / "stubs"
        make_stubs(stub_root, hidden_names)
        if uid is not None:
            _chown_tree(ipc_host, uid, uid)
            _chown_tree(work_copy, uid, uid)
        # The client connects to <ip>-<port> on the host; the kernel binds the same path inside
        # the sandbox, where the directory of <ip> is ipc_host, in the scratch. A symlink joins
        # the two, through this launcher's view of the files (its mount namespace).
        for name in PORT_NAMES:
            host_path = Path(f"{info['ip']}-{info[name]}")
            with _stop_deferred():
                host_path.symlink_to(f"/proc/{os.getpid()}/root{ipc_host / host_path.name}")
                links.append(host_path)
        cmd = build_command(
            bwrap=bwrap,
            info=info,
            connection_name=connection_file.name,
            ipc_host_dir=ipc_host,
            workdir=workdir,
            work_copy=work_copy,
            tmp_dir=tmp_dir,
            shm_dir=shm_dir,
            limits=limits,
            uid=uid,
            extra=extra,
            hidden=hidden,
            hidden_names=hidden_names,
            stub_root=stub_root,
            seccomp_fd=seccomp_fd,
            readonly=readonly_from_env(),
        )
        with _stop_deferred():
            cgroup = make_cgroup(limits)

        def in_the_child() -> None:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
            if cgroup is not None:
                cgroup.enter()

        with _stop_deferred():
            proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                pass_fds=(seccomp_fd,),
                preexec_fn=in_the_child,
            )
            running.append(proc)  # from now on SIGTERM and SIGHUP are passed on to it
        # Interrupts reach the kernel as messages (kernel.json: interrupt_mode "message").
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return supervise(proc, watch)
    finally:
        if cgroup is not None:
            cgroup.remove()
        if watch is not None and running:
            watch.measure()  # the kernel has ended: what it left in the scratch
            watch.write()  # with the final counts
        os.close(seccomp_fd)
        for link in links:
            if link.is_symlink():
                link.unlink()
        if top is not None:
            if mounted:
                unmount_scratch(top)
            shutil.rmtree(top, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``launch.py -f CONNECTION_FILE [extra ipykernel arguments]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-f", dest="connection_file", required=True, type=Path)
    args, extra = parser.parse_known_args(argv)
    try:
        return run(args.connection_file.resolve(), extra)
    except SandboxError as err:
        print(f"grader sandbox: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
