"""Configuration fragment: run every kernel nbgrader starts inside the grading sandbox.

Load it at the end of the course's nbgrader configuration::

    load_subconfig(str(Path(__file__).resolve().parent / "sandbox" / "nbgrader_config.py"))

It makes the kernel spec ``kernels/grader-sandbox`` discoverable (``JUPYTER_PATH``), selects it
for every execution regardless of the kernel named in a (possibly edited) submitted notebook, and
switches jupyter_client to the ``ipc`` transport: the sandboxed kernel has no network, so client
and kernel talk over Unix sockets ``<ip>-<port>``, where ``ip`` is an absolute path prefix in the
private Jupyter runtime directory.
"""

import os
from pathlib import Path

from jupyter_core.paths import jupyter_runtime_dir

c = get_config()  # noqa: F821 (provided by traitlets when it loads this file)

SANDBOX_DIR = Path(__file__).resolve().parent
KERNEL_NAME = "grader-sandbox"

_jupyter_path = [str(SANDBOX_DIR), *filter(None, [os.environ.get("JUPYTER_PATH")])]
os.environ["JUPYTER_PATH"] = os.pathsep.join(_jupyter_path)

c.NotebookClient.kernel_name = KERNEL_NAME
c.Execute.kernel_name = KERNEL_NAME

_runtime = Path(jupyter_runtime_dir())
_runtime.mkdir(mode=0o700, parents=True, exist_ok=True)
c.KernelManager.transport = "ipc"
c.KernelManager.ip = str(_runtime / f"grader-sandbox-{os.getpid()}")
