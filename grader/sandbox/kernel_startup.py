# Run by the sandboxed kernel before any cell: library routines that do the exercise's job
# become unavailable for the whole life of the kernel.
#
# The launcher mounts this file read-only into the sandbox (at ``STARTUP_PATH`` of launch.py) and
# starts the kernel with ``--IPKernelApp.exec_files=[<that path>]``; IPython executes it in the
# user namespace right after the shell is made, before the kernel answers any request.
#
# SymPy and mpmath are blocked when they are imported, not here: importing them costs about
# 0.5 s of CPU time, which a notebook that never imports them does not pay (when a notebook of
# the working folder, the one being graded, imports them, they are imported here, through the
# finder: at the kernel's start that costs less than in a cell). A finder first on
# sys.meta_path hands out their top-level packages with a loader that, once the package has
# run (every import path goes through it: `import sympy`, `from sympy.matrices.matrixbase import
# MatrixBase`, importlib.import_module, another module importing it, a reload, a fresh import
# after the modules were removed from sys.modules), applies the block before the import
# returns; a library imported already when this file runs is blocked at once. An audit hook,
# which cannot be removed, refuses to run the two packages' __init__ code by any other way (a
# finder put before this one, or this one removed): no code of the kernel reaches an unblocked
# copy through the import system.
#
# The block: each routine below is replaced, on its class (so every matrix, quaternion and
# mpmath context is covered), by a function that raises ``RuntimeError`` saying that the routine
# is not available while grading; the module-level aliases of mpmath (``mpmath.expm`` ... are
# bound methods of the global context ``mp``) are bound again to the replacements. Nothing
# refers to the original function objects afterwards, so they are freed: code in the kernel
# cannot get them back by changing the grading helpers, only by running the library's source
# again.
#
# It also caps the output a cell sends: after GRADER_SANDBOX_OUTPUT_CHARS characters of stream,
# display and result output in one cell (counted as the grading process counts them), the rest
# is dropped here, in the kernel, before it is sent: printing a lot then costs the kernel little
# time, and the grading process receives at most that much per cell. The grading process keeps
# its own, smaller cap (preprocessors.SafeExecute); code that removes this one only makes its own
# grading slower.
#
# If anything here fails, or the block cannot be applied to SymPy or mpmath when they are
# imported (another version of the library), the kernel exits (status 3) instead of running
# without the block; when the library's own import fails, what of it was loaded is blocked and
# the import raises as usual. Nothing is left in the user namespace; the functions
# here run with globals of their own (only the builtins), so names that the notebook defines
# (`type`, `len` ...) do not reach them.
#
# (Comments, not a docstring: a docstring would become __doc__ of the user namespace.)


def _grader_sandbox_block_shortcuts() -> None:
    import gc
    import importlib
    import os
    import sys
    from types import CodeType

    def fail(error: BaseException, where: str) -> None:
        print(
            f"grader sandbox: kernel_startup.py failed{where}: {error!r}",
            file=sys.stderr,
            flush=True,
        )
        os._exit(3)

    def unavailable(label: str, name: str):
        def routine(*args, **kwargs):
            raise RuntimeError(
                f"{label} is not available while grading: implement it with NumPy yourself"
            )

        routine.__name__ = routine.__qualname__ = name
        return routine

    def block(owner, names, label_of) -> None:
        for name in names:
            original = vars(owner)[name]  # KeyError: the library changed, stop the kernel
            replacement = unavailable(label_of(name), name)
            if isinstance(original, (staticmethod, classmethod)):
                replacement = staticmethod(replacement)
            setattr(owner, name, replacement)

    def calculus_of(owner) -> list[str]:
        # mpmath's matrix functions (these six at least), every method of their class (all
        # contexts: mp, fp, iv, and any new one).
        calculus = ["expm", "logm", "sqrtm", "cosm", "sinm", "powm"]
        return calculus + [
            name for name, value in vars(owner).items() if callable(value) and name not in calculus
        ]

    # SymPy's matrix functions: exp and log (also reached by sympy.exp(M), sympy.E**M), their
    # helpers of the Jordan blocks, and f(M) for any analytic f. SymPy's Quaternion: no
    # quaternion can be made, and its rotation methods are gone too.
    matrix_names = ("exp", "log", "analytic_func", "_eval_matrix_exp_jblock")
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
    sympy_matrix = "SymPy's Matrix.{}".format
    # Per library: (module, class, the routines of the class, their label).
    classes = {
        "mpmath": (
            (
                "mpmath.matrices.calculus",
                "MatrixCalculusMethods",
                calculus_of,
                "mpmath's {}".format,
            ),
        ),
        "sympy": (
            (
                "sympy.matrices.matrixbase",
                "MatrixBase",
                lambda _: (*matrix_names, "_eval_matrix_log_jblock"),
                sympy_matrix,
            ),
            (
                "sympy.matrices.immutable",
                "ImmutableRepMatrix",
                lambda _: ("analytic_func",),
                sympy_matrix,
            ),
            (
                "sympy.algebras.quaternion",
                "Quaternion",
                lambda _: quaternion_names,
                lambda name: "SymPy's Quaternion",
            ),
        ),
    }

    loading: set[str] = set()  # the libraries whose package runs through this file's loader

    def block_library(library: str, package) -> None:
        # The block of one library, whose top-level package has just run (or ran before).
        for module_name, class_name, names_of, label_of in classes[library]:
            owner = getattr(importlib.import_module(module_name), class_name)
            block(owner, names_of(owner), label_of)
        calculus = calculus_of(sys.modules["mpmath.matrices.calculus"].MatrixCalculusMethods)
        if library == "mpmath":
            mp = package.mp
            for context in (package.mp, package.fp, package.iv):
                for name in calculus:
                    vars(context).pop(name, None)  # an instance attribute would hide the class's
            modules = (package, sys.modules.get("mpmath.matrices"))
        else:
            mp, modules = sys.modules["mpmath"].mp, (package,)
        for module in modules:
            for name in calculus:
                if module is not None and name in vars(module):
                    setattr(module, name, getattr(mp, name))
        if not loading:  # (mpmath imported by SymPy: once SymPy is blocked too)
            gc.collect()

    def block_loaded(library: str) -> None:
        # The library's own import failed: what of it is loaded already is blocked all the same.
        for module_name, class_name, names_of, label_of in classes[library]:
            owner = getattr(sys.modules.get(module_name), class_name, None)
            if owner is not None:
                block(owner, names_of(owner), label_of)

    def blocking(library: str, exec_module):
        def run(module) -> None:
            profile = sys.getprofile()  # the helpers' shortcut checks are not about the import
            sys.setprofile(None)
            loading.add(library)
            try:
                try:
                    exec_module(module)
                except BaseException:
                    try:
                        block_loaded(library)
                    except BaseException as error:
                        fail(error, f" to block {library}")
                    raise
                finally:
                    loading.discard(library)
                try:
                    block_library(library, module)
                except BaseException as error:
                    fail(error, f" to block {library}")
            finally:
                sys.setprofile(profile)

        return run

    class Finder:
        # First on sys.meta_path: the packages sympy and mpmath, as the finders after it find
        # them, with a loader that blocks them once they have run.
        def find_spec(self, name, path=None, target=None):
            if name not in classes:
                return None
            spec = None
            finders = sys.meta_path
            for finder in finders[finders.index(self) + 1 :] if self in finders else ():
                find_spec = getattr(finder, "find_spec", None)
                spec = None if find_spec is None else find_spec(name, path, target)
                if spec is not None:
                    break
            if spec is None:
                return None
            exec_module = getattr(spec.loader, "exec_module", None)
            if exec_module is None:
                fail(ImportError(f"no loader to block {name} with: {spec!r}"), "")
            spec.loader.exec_module = blocking(name, exec_module)  # a new loader for each spec
            return spec

    suffixes = tuple(os.sep + os.path.join(library, "__init__.py") for library in classes)
    refused = ImportError
    code_type = CodeType

    def audit(event: str, args: tuple) -> None:
        # Every exec(): the module code of sympy/__init__.py or mpmath/__init__.py runs only
        # through the finder's loader. (Called for every audit event: cheap, and no names of
        # the user namespace.)
        if event != "exec":
            return
        code = args[0]
        if code.__class__ is code_type and code.co_filename.endswith(suffixes):
            library = code.co_filename.rsplit(os.sep, 2)[-2]
            if code.co_name == "<module>" and library not in loading:
                raise refused(
                    f"{library} can be imported only through the grading sandbox's import hook "
                    "(first on sys.meta_path)",
                    name=library,
                )

    sys.meta_path.insert(0, Finder())
    sys.addaudithook(audit)
    for library in ("mpmath", "sympy"):  # imported before this file ran
        if library in sys.modules:
            block_library(library, sys.modules[library])
    # The notebook in the working folder (the one being graded) imports them: they are imported
    # now, through the finder, while the kernel starts, which costs less than in its cell.
    for entry in os.scandir("."):
        if entry.name.endswith(".ipynb") and entry.is_file():
            try:
                with open(entry.path, "rb") as notebook:
                    text = notebook.read(1 << 24)
            except OSError:
                continue
            for library in ("mpmath", "sympy"):
                if f"import {library}".encode() in text or f"from {library}".encode() in text:
                    importlib.import_module(library)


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


def _grader_sandbox_start(*functions) -> None:
    # Each function with globals of its own: only the builtins.
    import builtins
    from types import FunctionType

    for function in functions:
        FunctionType(function.__code__, {"__builtins__": builtins})()


try:
    _grader_sandbox_start(_grader_sandbox_block_shortcuts, _grader_sandbox_cap_output)
except BaseException as error:  # never a kernel without the block
    import os
    import sys

    print(f"grader sandbox: kernel_startup.py failed: {error!r}", file=sys.stderr, flush=True)
    os._exit(3)
finally:
    del _grader_sandbox_block_shortcuts, _grader_sandbox_cap_output, _grader_sandbox_start
