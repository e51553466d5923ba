"""How a student's results are judged: one message per failed check, or None.

The comparison behind every test of the exercise ``so3-exp-log``, in one place for both sides:

- the grading process imports this module and judges the results a hidden test cell sent back
  (``safeguards.CompareResults``), with the expected values computed outside the kernel from
  the reference module ``solutions/``;
- ``make_assignment.py`` copies this file's code into the notebook's read-only helpers cell, where
  the visible tests use it on the worked examples a student sees.

``results`` holds one ``(value, problem)`` pair per input, in order: the student's value (an
array) and ``None``, or ``None`` and what went wrong (``"raised ValueError: ..."``, ``"did not
return within 2 s ..."``, ``"calls scipy.linalg.expm"``). Only NumPy and the standard library
are used: this code also runs in the student's kernel.
"""

import textwrap

import numpy as np

# What to do instead of a library routine that does the function's job.
ADVICE = {
    "hat": "build the matrix from the entries of w yourself",
    "vee": "read the entries of W yourself",
    "exp_so3": "implement Rodrigues' formula yourself",
    "log_so3": "implement the logarithm yourself",
}
LINE_WIDTH = 95
# The MIME type of the output by which a graded test cell sends its results to the grader.
RESULTS_MIME = "application/vnd.so3-grading.results+json"


def show(x):
    """An input, printed so that it can be pasted back (shortest round-trip digits)."""
    text = np.array2string(
        np.asarray(x), separator=", ", floatmode="unique", prefix="np.array(", max_line_width=100
    )
    return f"np.array({text})"


def shortcut_message(name, regime, problem):
    """The message for a call that used a forbidden routine, or None for another problem."""
    if not problem.startswith("calls "):
        return None
    advice = ADVICE.get(name, "write it yourself with NumPy")
    if problem == "calls sys.setprofile":
        advice = "a graded function may not switch off the profiler of the grading helpers"
    return textwrap.fill(f"{name} {problem}: {advice} ({regime}).", LINE_WIDTH)


def compare(name, regime, inputs, results, expected, *, atol, rtol=0.0, either_sign=None, hint=""):
    """The failure message for these results, or None when every input passes.

    Input i passes when max |value_i - expected_i| <= atol + rtol * max |expected_i| (with
    either_sign[i] true, -expected_i is accepted too), value_i has the expected shape and is
    finite. A missing result (fewer results than inputs) fails. The message names the function,
    the regime, the size of the error, the worst input and the hint.
    """
    inputs = np.asarray(inputs, dtype=float)
    expected = np.asarray(expected, dtype=float)
    for _value, problem in results:
        if problem is not None:
            message = shortcut_message(name, regime, problem)
            if message is not None:
                return message
    failures = []  # (badness, what happened, input index)
    for i in range(len(inputs)):
        value, problem = results[i] if i < len(results) else (None, "was not called")
        if problem is None:
            value = np.asarray(value, dtype=float)
            if value.shape != expected[i].shape:
                problem = f"returned an array of shape {value.shape} (expected {expected[i].shape})"
            elif not np.all(np.isfinite(value)):
                problem = "returned NaN or infinity"
        if problem is not None:
            failures.append((np.inf, f"the function {problem}", i))
            continue
        error = np.max(np.abs(value - expected[i]))
        if either_sign is not None and either_sign[i]:
            error = min(error, np.max(np.abs(value + expected[i])))
        allowed = atol + rtol * np.max(np.abs(expected[i]))
        if error > allowed:
            badness = error / allowed if allowed > 0 else np.inf
            what = f"the result is off by {error:.2g} (allowed {allowed:.1g})"
            failures.append((badness, what, i))
    if not failures:
        return None
    _badness, what, i = max(failures, key=lambda failure: failure[0])
    summary = f"{name}: {regime} {what} ({len(failures)} of {len(inputs)} inputs fail)."
    return (
        f"{textwrap.fill(summary, LINE_WIDTH)}\nWorst input:\n{show(inputs[i])}\n"
        + textwrap.fill(f"Hint: {hint}", LINE_WIDTH)
    )


def compare_verdicts(name, regime, labels, results, expected, *, hint=""):
    """The failure message for these verdicts, or None when each is the expected True/False.

    ``results[i]`` is ``(value, problem)`` for the case ``labels[i]``; a value that is not the
    bool ``expected[i]`` (a string stands for a value of another type) fails.
    """
    wrong = []
    for i, (label, want) in enumerate(zip(labels, expected, strict=True)):
        value, problem = results[i] if i < len(results) else (None, "was not called")
        if problem is None and value is not want:
            shown = value if isinstance(value, str) else repr(value)
            problem = f"returned {shown} (expected {want})"
        if problem is not None:
            wrong.append(f"for {label} the function {problem}")
    if not wrong:
        return None
    summary = textwrap.fill(f"{name}: {regime}: {'; '.join(wrong)}.", LINE_WIDTH)
    return f"{summary}\n" + textwrap.fill(f"Hint: {hint}", LINE_WIDTH)


def pass_line(name, regime, count, verdicts=False):
    """The line a passed check prints, e.g. 'hat: for generic vectors: all 12 inputs pass.'"""
    what = "verdicts right" if verdicts else "inputs pass"
    return f"{name}: {regime}: all {count} {what}."
