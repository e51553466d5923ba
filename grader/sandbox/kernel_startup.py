# Run by the sandboxed kernel before any cell: library routines that do the exercise's job
# become unavailable for the whole life of the kernel.
#
# The launcher mounts this file read-only into the sandbox (at ``STARTUP_PATH`` of launch.py) and
# starts the kernel with ``--IPKernelApp.exec_files=[<that path>]``; IPython executes it in the
# user namespace right after the shell is made, before the kernel answers any request. Each routine
# below is replaced, on its class (so every matrix, quaternion and mpmath context is covered), by
# a function that raises ``RuntimeError`` saying that the routine is not available while grading;
# the module-level aliases of mpmath (``mpmath.expm`` ... are bound methods of the global context
# ``mp``) are bound again to the replacements. Nothing refers to the original function objects
# afterwards, so they are freed: code in the kernel cannot get them back by changing the grading
# helpers, only by running the library's source again.
#
# It also caps the output a cell sends: after GRADER_SANDBOX_OUTPUT_CHARS characters of stream,
# display and result output in one cell (counted as the grading process counts them), the rest
# is dropped here, in the kernel, before it is sent: printing a lot then costs the kernel little
# time, and the grading process receives at most that much per cell. The grading process keeps
# its own, smaller cap (preprocessors.SafeExecute); code that removes this one only makes its own
# grading slower.
#
# If anything here fails, the kernel exits (status 3) instead of running without the block.
# Nothing is left in the user namespace.
#
# (Comments, not a docstring: a docstring would become __doc__ of the user namespace.)


def _grader_sandbox_block_shortcuts() -> None:
    import gc
    import sys

    import mpmath
    import sympy  # noqa: F401  (the whole package, as every notebook imports it)
    from mpmath.matrices.calculus import MatrixCalculusMethods
    from sympy.algebras.quaternion import Quaternion
    from sympy.matrices.immutable import ImmutableRepMatrix
    from sympy.matrices.matrixbase import MatrixBase

    def unavailable(label: str, name: str):
        def routine(*args, **kwargs):
            raise RuntimeError(
                f"{label} is not available while grading: implement it with NumPy yourself"
            )

        routine.__name__ = routine.__qualname__ = name
        return routine

    def block(owner, names, label_of):
        for name in names:
            original = vars(owner)[name]  # KeyError: the library changed, stop the kernel
            replacement = unavailable(label_of(name), name)
            if isinstance(original, (staticmethod, classmethod)):
                replacement = staticmethod(replacement)
            setattr(owner, name, replacement)

    # SymPy's matrix functions: exp and log (also reached by sympy.exp(M), sympy.E**M), their
    # helpers of the Jordan blocks, and f(M) for any analytic f.
    matrix_names = ("exp", "log", "analytic_func", "_eval_matrix_exp_jblock")
    block(MatrixBase, (*matrix_names, "_eval_matrix_log_jblock"), "SymPy's Matrix.{}".format)
    block(ImmutableRepMatrix, ("analytic_func",), "SymPy's Matrix.{}".format)
    # SymPy's Quaternion: no quaternion can be made, and its rotation methods are gone too.
    quaternion_names = (
        "__new__",
        "from_axis_angle",
        "to_rotation_matrix",
        "from_rotation_matrix",
        "to_axis_angle",
        "exp",
        "log",
        "rotate_point",
        "from_euler",
        "to_euler",
        "pow_cos_sin",
    )
    block(Quaternion, quaternion_names, lambda name: "SymPy's Quaternion")
    # mpmath's matrix functions (these six at least), every method of their class (all
    # contexts: mp, fp, iv, and any new one).
    calculus = ["expm", "logm", "sqrtm", "cosm", "sinm", "powm"]
    calculus += [
        name
        for name, value in vars(MatrixCalculusMethods).items()
        if callable(value) and name not in calculus
    ]
    block(MatrixCalculusMethods, calculus, "mpmath's {}".format)
    for context in (mpmath.mp, mpmath.fp, mpmath.iv):
        for name in calculus:
            vars(context).pop(name, None)  # an instance attribute would hide the class's
    for module in (mpmath, sys.modules.get("mpmath.matrices"), sys.modules.get("sympy")):
        for name in calculus:
            if module is not None and name in vars(module):
                setattr(module, name, getattr(mpmath.mp, name))
    gc.collect()


def _grader_sandbox_cap_output() -> None:
    import os

    from ipykernel.displayhook import ZMQShellDisplayHook
    from ipykernel.iostream import OutStream
    from ipykernel.zmqshell import ZMQDisplayPublisher

    limit = int(os.environ.get("GRADER_SANDBOX_OUTPUT_CHARS") or 1_000_000)
    if limit <= 0:
        raise ValueError(f"GRADER_SANDBOX_OUTPUT_CHARS must be positive, got {limit}")
    notice = f"\n[output cut in the kernel: more than {limit} characters in this cell]\n"
    state = {"cell": None, "chars": 0, "noted": False}

    def admit(parent, size):
        # Of an output of `size` characters, how many the current cell (the request that the
        # output answers) may still send, and whether the notice goes with it (once per cell).
        cell = (parent or {}).get("msg_id")
        if cell != state["cell"]:
            state.update(cell=cell, chars=0, noted=False)
        left = limit - state["chars"]
        state["chars"] += size
        if size <= left:
            return size, False
        noted, state["noted"] = state["noted"], True
        return max(left, 0), not noted

    def data_size(data):
        return sum(len(str(value)) for value in (data or {}).values())

    stream_write = OutStream.write
    display_publish = ZMQDisplayPublisher.publish
    result_write = ZMQShellDisplayHook.write_format_data

    def write(self, string):
        if not isinstance(string, str):
            return stream_write(self, string)  # its own TypeError
        keep, note = admit(self.parent_header, len(string))
        if keep == len(string):
            return stream_write(self, string)
        if keep or note:
            stream_write(self, string[:keep] + (notice if note else ""))
        return len(string)

    def publish(self, data, *args, **kwargs):
        size = data_size(data)
        if admit(self.parent_header, size)[0] == size:
            return display_publish(self, data, *args, **kwargs)
        return None

    def write_format_data(self, format_dict, md_dict=None):
        size = data_size(format_dict)
        if admit(self.parent_header, size)[0] != size:
            format_dict = {}  # an empty result is not sent
        return result_write(self, format_dict, md_dict)

    write.__name__ = write.__qualname__ = "write"
    publish.__name__ = publish.__qualname__ = "publish"
    write_format_data.__name__ = write_format_data.__qualname__ = "write_format_data"
    OutStream.write = write
    ZMQDisplayPublisher.publish = publish
    ZMQShellDisplayHook.write_format_data = write_format_data


try:
    _grader_sandbox_block_shortcuts()
    _grader_sandbox_cap_output()
except BaseException as error:  # never a kernel without the block
    import os
    import sys

    print(f"grader sandbox: kernel_startup.py failed: {error!r}", file=sys.stderr, flush=True)
    os._exit(3)
finally:
    del _grader_sandbox_block_shortcuts, _grader_sandbox_cap_output
