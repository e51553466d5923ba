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


try:
    _grader_sandbox_block_shortcuts()
except BaseException as error:  # never a kernel without the block
    import os
    import sys

    print(f"grader sandbox: kernel_startup.py failed: {error!r}", file=sys.stderr, flush=True)
    os._exit(3)
finally:
    del _grader_sandbox_block_shortcuts
