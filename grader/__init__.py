"""The grading engine of the course (instructors only; grader/README.md).

Every command imports nbgrader, which imports nbformat's validator, which imports jsonschema;
jsonschema then compiles, at import, the grammars of the package ``rfc3987-syntax`` (installed
with jupyter's event schemas) for its ``iri`` and ``iri-reference`` string formats: more than a
second per process, for formats that no schema nbformat or nbgrader validate against uses (and
nbformat checks no format). The name is taken here, before anything imports jsonschema, so
that jsonschema finds no such package and leaves those two formats unchecked.
"""

import sys

sys.modules.setdefault("rfc3987_syntax", None)  # type: ignore[assignment]
