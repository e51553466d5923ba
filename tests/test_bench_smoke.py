"""Smoke run of the benchmarks (bench/run.py --smoke, without the grading, parallel grading and
book sections, which grade and build for minutes: `make bench` runs them): the numerics and the
class report run at tiny sizes and their tables have the expected rows with numbers in them; the
tables of the grading, parallel grading and book sections are made from made-up results and
checked the same way. No time is asserted."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"[-+]?\d+(\.\d+)?([eE][-+]?\d+)?")

SMOKE = ("--smoke", "--skip-grading", "--skip-parallel", "--skip-book")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "RESULTS.md"
    result = subprocess.run(
        [sys.executable, "-m", "bench.run", *SMOKE, "--output", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return {"stdout": result.stdout, "text": out.read_text()}


def rows(text: str) -> dict[str, list[list[str]]]:
    """Table rows (cells) by the first cell, separator lines left out."""
    table: dict[str, list[list[str]]] = {}
    for line in text.splitlines():
        if line.startswith("|") and not line.startswith("| ---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            table.setdefault(cells[0], []).append(cells)
    return table


def section(text: str, title: str) -> str:
    """The part of the report from the paragraph starting with ``**title**`` to the next bold
    title (another section's table may have rows with the same first cell)."""
    part = text[text.index(f"**{title}**") :]
    following = part.find("\n**", 1)
    return part if following < 0 else part[:following]


def is_number(cell: str) -> bool:
    return NUMBER.fullmatch(cell) is not None and float(cell) >= 0


def test_results_file_names_the_machine_and_holds_the_printed_tables(smoke) -> None:
    text = smoke["text"]
    assert re.search(r"^- CPU: .+, \d+ cores", text, re.M)
    for name in ("Python 3.", "numpy ", "scipy ", "Date: 20"):
        assert name in text, f"{name!r} missing from the machine description"
    assert smoke["stdout"].strip() in text


def test_speed_rows_for_both_functions_at_each_batch_size(smoke) -> None:
    table = rows(smoke["text"])
    for function in ("exp_so3", "log_so3", "exp_se3", "log_se3"):
        found = table.get(function, [])
        assert [r[1] for r in found] == ["1", "10", "100"], found
        for row in found:
            assert all(is_number(c) for c in row[2:7]), row
            assert float(row[2]) > 0 and float(row[3]) > 0, row


def test_jacobian_rows_at_each_batch_size(smoke) -> None:
    section = smoke["text"].split("**SE(3) Jacobian**", 1)
    assert len(section) == 2, "no SE(3) Jacobian table"
    table = rows(section[1].split("\n\n", 2)[1])
    assert table.pop("batch"), "no header row"
    found = [row for batch in table.values() for row in batch]
    assert [r[0] for r in found] == ["1", "10", "100"], found
    for row in found:
        jacobian, exp, per_second, ratio = (float(c) for c in row[1:5])
        assert jacobian > 0 and exp > 0 and per_second > 0, row
        assert ratio == pytest.approx(jacobian / exp, rel=0.02, abs=0.01), row


def test_accuracy_rows_for_every_regime_with_small_errors(smoke) -> None:
    table = rows(smoke["text"])
    for regime in ("tiny", "moderate", "near pi", "pi", "past pi"):
        (row,) = table[regime]
        assert row[2] == "10"
        errors = [float(c) for c in row[3:7] if is_number(c)]
        assert len(errors) == 4, row
        # float64 results against a 50-digit reference: far below 1e-10, never exactly 0 at pi
        assert max(errors) < 1e-10, row
    assert min(float(c) for c in table["pi"][0][3:7]) > 0


def test_the_sections_left_out_do_not_run(smoke) -> None:
    text = smoke["text"]
    for section in ("**Grading cost**", "**Parallel grading**", "**Book**", "Command cost"):
        assert section not in text


def test_grading_rows_floor_autograde_and_parallel() -> None:
    from bench import grading_cost, run

    floor = grading_cost.Floor(1.6, 1.9, 0.8, 1, 2.4, 2.0)
    autograde = grading_cost.Autograde(1, 4.0, 3.0, 1, [2.5], None)
    unsandboxed = grading_cost.Autograde(1, 3.2, 2.4, 1, [1.9], False)
    parallel = grading_cost.Parallel(2, 2, 5.0, 7.5, 2, 0)
    table = rows("\n".join(run.grading_table([autograde], unsandboxed, floor, parallel)))
    floor_row = next(v for k, v in table.items() if k.startswith("floor: "))[0]
    autograde_rows = next(v for k, v in table.items() if "course.py autograde" in k)
    per_student = next(v for k, v in table.items() if k.startswith("of which nbgrader"))[0]
    parallel_row = next(v for k, v in table.items() if "nbgrader autograde --student" in k)[0]
    sandboxed = table["the same in the course's sandboxed kernel"][0]
    unsandboxed_row = next(v for k, v in table.items() if "SO3_SANDBOX=0" in k)[0]
    assert [r[1] for r in autograde_rows] == ["1"]
    for row in [floor_row, sandboxed, *autograde_rows, per_student, unsandboxed_row, parallel_row]:
        assert all(is_number(c) for c in row[1:5]), row
    for row in [*autograde_rows, unsandboxed_row, parallel_row]:
        assert is_number(row[5]), row  # cores busy
    assert float(floor_row[2]) > 0
    assert parallel_row[1] == "2" and "2/2 graded full marks" in parallel_row[0], parallel_row
    # wall, s per submission, x floor and cores busy of the autograde row: 4.0 s for one,
    # 4.0 / 1.6 = 2.50 times the floor, 3.0 / 4.0 = 0.75 cores
    assert autograde_rows[0][2:6] == ["4.00", "4.00", "2.50", "0.75"], autograde_rows
    assert per_student[2:4] == ["2.50", "2.50"], per_student


def test_book_rows_clean_and_cached_build() -> None:
    from bench import book_build, run

    build = book_build.BookBuild(
        80.0, 3.1, True, True, 2, 20.5, "book/04-exp-is-a-rotation.md", 8.0, ("-W",), True
    )
    table = rows("\n".join(run.book_table(build)))
    clean = next(v for k, v in table.items() if k.startswith("clean build"))[0]
    cached = table["cached rebuild (nothing changed)"][0]
    slowest = next(v for k, v in table.items() if k.startswith("slowest notebook: "))[0]
    assert clean[2] == "ok" and cached[2] == "ok"
    for row in (clean, cached, slowest):
        assert is_number(row[1]), row
    assert "04-exp-is-a-rotation" in slowest[0]
    assert "(2 notebooks executed)" in clean[0] and clean[1] == "80.0"
    failed = book_build.BookBuild(80.0, 3.1, False, True, 2, 20.5, "x.md", 8.0, ("-W",), True)
    assert rows("\n".join(run.book_table(failed)))[clean[0]][0][2] == "FAILED"


def test_class_report_row_for_the_generated_class(smoke) -> None:
    assert (
        "**Class report** (`course.py report` on a generated gradebook of 20 students"
        in (smoke["text"])
    )
    (row,) = rows(section(smoke["text"], "Class report"))["20"]
    assert all(is_number(c) for c in row[1:4]), row
    assert float(row[1]) > 0 and float(row[2]) > 0, row


def test_parallel_grading_rows_and_the_identical_grades_verdict() -> None:
    from bench import parallel_grading, run

    header = ["student", "assignment", "notebook", "grade_id", "score", "max_score", "status"]
    grades = [header, ["ann", "so3-exp-log", "so3_exp_log", "hat_generic", "2", "2", "graded"]]
    runs = [
        parallel_grading.Run(jobs, 4, wall, 0.9 * wall * jobs, [wall / 4] * 4, grades)
        for jobs, wall in ((1, 20.0), (2, 11.0))
    ]
    comparison = parallel_grading.Comparison(runs, 1, [], (1, 1, 1), (1, 1, 1))
    text = "\n".join(run.parallel_table(comparison))
    assert "**Parallel grading** (`course.py autograde so3-exp-log --jobs 1` against" in text
    assert "the same 4 submissions, 1 of them with a mistake" in text
    table = rows(text)
    (one,), (two,) = table["jobs 1"], table["jobs 2"]
    for row in (one, two):
        assert row[1] == "4", row
        assert all(is_number(c) for c in row[2:7]), row
        assert float(row[2]) > 0, row
    assert one[6] == "1.00", one  # jobs 1 against itself
    # the speed-up printed below the table is the ratio of the two walls in the table
    speedup = re.search(r"^Speed-up of `--jobs 2`: (\d+\.\d\d)× \(goal: >= 1\.7×", text, re.M)
    assert speedup, text
    assert float(speedup.group(1)) == pytest.approx(float(one[2]) / float(two[2]), abs=0.02)
    assert speedup.group(1) == "1.82"  # 20 / 11
    assert "`grades-by-question.csv` of the two runs: identical" in text


def test_differing_grades_are_printed_and_make_the_bench_fail(monkeypatch, capsys) -> None:
    from bench import parallel_grading, run

    header = ["student", "assignment", "notebook", "grade_id", "score", "max_score", "status"]
    one = [header, ["ann", "so3-exp-log", "so3_exp_log", "hat_generic", "2", "2", "graded"]]
    other = [header, ["ann", "so3-exp-log", "so3_exp_log", "hat_generic", "0", "2", "graded"]]
    assert parallel_grading.differences(one, [list(r) for r in one]) == []
    (line,) = parallel_grading.differences(one, other)
    assert "'hat_generic', '2'" in line and "'hat_generic', '0'" in line, line

    def fake(n: int) -> parallel_grading.Comparison:
        runs = [
            parallel_grading.Run(jobs, n, wall, wall, [wall / n] * n, rows)
            for jobs, wall, rows in ((1, 20.0, one), (2, 10.0, other))
        ]
        return parallel_grading.Comparison(
            runs, 0, parallel_grading.differences(one, other), (1, 1, 1), (1, 1, 1)
        )

    monkeypatch.setattr(parallel_grading, "parallel_grading", fake)
    argv = ["--smoke", "--skip-numerics", "--skip-grading", "--skip-report", "--skip-book"]
    assert run.main([*argv, "--parallel-submissions", "3"]) == 1
    out = capsys.readouterr().out
    assert "`grades-by-question.csv` of the two runs: DIFFERENT" in out
    assert "'hat_generic', '0'" in out
    assert "Speed-up of `--jobs 2`: 2.00×" in out
