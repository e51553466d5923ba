"""The gradebook on a real PostgreSQL server (``SO3_GRADEBOOK_URL``): a few submissions of the
shared batch (tests/batch.py, graded into the default SQLite gradebook), graded again in a copy
of the course into a throw-away PostgreSQL cluster (tests/postgres.py) by two grading processes
at once (``--shard 1/2`` and ``2/2``), give the batch's rows of the CSV files row by row, and
the grades are in PostgreSQL's tables. The cluster fixture itself is tested first."""

from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
from nbgrader.dbutil import _temp_alembic_ini

from tests.assignments import ASSIGNMENTS
from tests.batch import BATCH_SETTINGS, BROKEN, BUGGY, FULL, Batch, CourseShell
from tests.course_copy import copy_course, course_env
from tests.postgres import SERVER_USER, PostgresMissingError, running_cluster, server_binaries

ASSIGNMENT = ASSIGNMENTS[0].name  # one assignment is enough: the gradebook is the same code
STUDENTS = (BROKEN, BUGGY, FULL)  # graded again into PostgreSQL
# what --shard K/2 grades (every second of the sorted students): broken_json fails, full is
# recorded, while the other process records buggy
SHARDS = ((BROKEN, FULL), (BUGGY,))

# the shared batch: graded once, by the one worker of the group "batch" (conftest.py)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("batch")]


# -- the cluster fixture -------------------------------------------------------------------


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return ") Z " not in Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False


def test_cluster_runs_unprivileged_on_a_unix_socket_only(postgres_cluster) -> None:
    rows = postgres_cluster.query(
        "postgres",
        "SELECT current_setting('listen_addresses'), current_setting('unix_socket_directories'),"
        " current_setting('data_directory'), current_user",
    )
    listen, sockets, data, user = rows[0]
    assert listen == ""  # no TCP socket at all
    assert Path(sockets) == postgres_cluster.socket_dir
    assert Path(data) == postgres_cluster.data
    assert user == SERVER_USER
    folder = postgres_cluster.folder.stat()
    assert stat.S_IMODE(folder.st_mode) == 0o700
    assert (postgres_cluster.socket_dir / ".s.PGSQL.5432").is_socket()
    server_uid = Path(f"/proc/{postgres_cluster.postmaster_pid()}").stat().st_uid
    assert server_uid == folder.st_uid == postgres_cluster.data.stat().st_uid
    if os.geteuid() == 0:
        assert server_uid != 0


def test_two_clusters_side_by_side_then_removed_even_when_the_test_fails(postgres_cluster) -> None:
    """A second cluster beside the module's (as two pytest-xdist workers start them) does not
    meet it; leaving its block with an exception stops its server and removes its folder, and
    the module's goes on."""
    second = None
    with pytest.raises(RuntimeError, match="the test failed"):
        with running_cluster() as second:
            clusters = [postgres_cluster, second]
            assert postgres_cluster.folder != second.folder
            for number, cluster in enumerate(clusters, start=1):
                cluster.create_database("same_name")
                cluster.query("same_name", "CREATE TABLE t (n integer)")
                cluster.query("same_name", "INSERT INTO t VALUES (%s) RETURNING n", (number,))
            assert postgres_cluster.query("same_name", "SELECT n FROM t") == [(1,)]
            assert second.query("same_name", "SELECT n FROM t") == [(2,)]
            pids = [cluster.postmaster_pid() for cluster in clusters]
            assert all(pid is not None and _alive(pid) for pid in pids)
            raise RuntimeError("the test failed")
    assert second is not None
    assert not second.folder.exists()
    assert not _alive(pids[1])
    assert _alive(pids[0]) and postgres_cluster.query("same_name", "SELECT n FROM t") == [(1,)]


def test_without_postgresql_the_fixture_says_what_to_install(tmp_path: Path) -> None:
    with pytest.raises(PostgresMissingError, match=r"postgresql \(`make debs`\)"):
        server_binaries(tmp_path)
    with pytest.raises(PostgresMissingError):
        with running_cluster(tmp_path):
            pass
    for version in ("9.6", "15", "16", "17beta"):
        folder = tmp_path / version / "bin"
        folder.mkdir(parents=True)
        for tool in ("initdb", "pg_ctl", "postgres"):
            (folder / tool).write_text("#!/bin/sh\n")
            (folder / tool).chmod(0o755)
    (tmp_path / "16" / "bin" / "postgres").chmod(0o644)  # not a complete server
    assert server_binaries(tmp_path) == tmp_path / "15" / "bin"


# -- a part of the shared batch graded into PostgreSQL, by two processes at once ---------------


def on_postgres(url: str) -> dict[str, str]:
    """The environment of the course's commands with the gradebook at ``url``."""
    return course_env(SO3_GRADEBOOK_URL=url, **BATCH_SETTINGS)


def copy_part(
    batch: Batch, shell: CourseShell, url: str, students: tuple[str, ...]
) -> dict[str, subprocess.CompletedProcess]:
    """The course copy of ``shell`` with gradebook ``url``: the first assignment released, and
    the submissions of ``students`` to it taken from the shared batch."""
    course = shell.root
    runs = {"release": shell.run("release", ASSIGNMENT, env=on_postgres(url))}
    assert runs["release"].returncode == 0, runs["release"].stderr
    for student in students:
        shutil.copytree(
            batch.root / "grader" / "submitted" / student / ASSIGNMENT,
            course / "grader" / "submitted" / student / ASSIGNMENT,
        )
    return runs


def read_csvs(course: Path) -> dict[str, list[dict]]:
    csvs = {}
    for name in ("grades.csv", "grades-by-question.csv"):
        with (course / "grader" / name).open(newline="") as handle:
            csvs[name] = list(csv.DictReader(handle))
    return csvs


def batch_rows(batch: Batch, name: str, students: tuple[str, ...]) -> list[dict]:
    """The shared batch's rows of CSV file ``name`` for ``students`` and the first assignment."""
    rows = batch.totals if name == "grades.csv" else batch.by_question
    key = "student_id" if name == "grades.csv" else "student"
    return [r for r in rows if r["assignment"] == ASSIGNMENT and r[key] in students]


def shards(shell: CourseShell, url: str) -> list[subprocess.CompletedProcess]:
    """``autograde --shard 1/2`` and ``--shard 2/2`` started at the same time (as two machines
    sharing the course folder would), both with the gradebook at ``url`` (the output of each:
    stdout and stderr as one stream)."""
    command = ("autograde", ASSIGNMENT, "--jobs", "1", "--shard")
    return shell.run_all(*[(*command, f"{k}/2") for k in (1, 2)], env=on_postgres(url), merge=True)


@pytest.fixture(scope="module")
def graded(batch, tmp_path_factory, postgres_cluster) -> dict:
    """STUDENTS of the shared batch graded again, into PostgreSQL, by two grading processes
    at once (SHARDS), and exported (the course's commands in one course shell, each its own
    process: tests/batch.py)."""
    url = postgres_cluster.create_database("gradebook")
    course = copy_course(tmp_path_factory.mktemp("postgres"), assignments=(ASSIGNMENT,))
    with CourseShell(course, course_env()) as shell:
        runs = copy_part(batch, shell, url, STUDENTS)
        runs["autograde"] = shards(shell, url)
        runs["grades"] = shell.run("grades", ASSIGNMENT, env=on_postgres(url))
    return {"course": course, "runs": runs, "url": url, **read_csvs(course)}


def graded_by(out: str) -> set[str]:
    """The students whose progress line ("[k/n] student: ...") an autograde output has."""
    return {line.split("] ", 1)[1].split(":", 1)[0] for line in out.splitlines() if "] " in line}


def test_two_grading_processes_share_the_class_on_one_postgresql(graded, postgres_cluster) -> None:
    """Each submission is graded by exactly the process of its shard (SHARDS), the two
    together all of them, into the one gradebook; the process that had broken_json fails
    (exit 1), the other one succeeds, and each says how many of its own it graded. (Together
    they give the CSV files of one process on SQLite, the shared batch: the tests below.)"""
    runs = graded["runs"]["autograde"]
    outs = [r.stdout for r in runs]
    assert [graded_by(out) for out in outs] == [set(share) for share in SHARDS], outs
    assert [r.returncode for r in runs] == [1, 0], outs
    for share, out in zip(SHARDS, outs, strict=True):
        assert f"graded {len(share) - (BROKEN in share)} of {len(share)} submissions" in out
    assert sorted(s for share in SHARDS for s in share) == sorted(STUDENTS)
    count = postgres_cluster.query("gradebook", "SELECT count(*) FROM submitted_assignment")
    assert count == [(len(STUDENTS) - 1,)]  # broken_json: nothing recorded


def test_the_part_is_graded_into_postgresql_as_in_the_batch(graded) -> None:
    assert graded["runs"]["grades"].returncode == 0, graded["runs"]["grades"]
    totals = {row["student_id"]: row for row in graded["grades.csv"]}
    assert sorted(totals) == sorted(STUDENTS)
    assert totals[FULL]["score"] == totals[FULL]["max_score"]
    assert float(totals[FULL]["max_score"]) > 0
    assert 0 < float(totals[BUGGY]["score"]) < float(totals[FULL]["score"])
    assert totals[BROKEN]["status"] == "ungraded"
    assert totals[BROKEN]["score"] == "ungraded"


@pytest.mark.parametrize("name", ["grades.csv", "grades-by-question.csv"])
def test_postgres_gives_the_csv_files_of_sqlite_row_by_row(batch, graded, name: str) -> None:
    """Every column is compared: no column differs between the two gradebooks (the batch has
    no due date and no timestamp.txt, so those columns are empty in both). The rows are
    compared in the order of their student and grade id: nbgrader's export lists students in
    the order they entered the gradebook, and each grading process adds its own share."""
    sqlite, postgres = batch_rows(batch, name, STUDENTS), graded[name]
    assert len(postgres) == len(sqlite) >= len(STUDENTS)

    def key(row: dict) -> tuple[str, str]:
        return row.get("student_id", row.get("student")), row.get("grade_id", "")

    for row_sqlite, row_postgres in zip(
        sorted(sqlite, key=key), sorted(postgres, key=key), strict=True
    ):
        assert row_postgres == row_sqlite


def test_the_grades_are_in_postgresql(graded, postgres_cluster) -> None:
    """Each total of grades.csv (graded submissions) is the sum of the grade rows in
    PostgreSQL, each score of grades-by-question.csv its own row; the course copy has no SQLite
    gradebook."""
    course = graded["course"]
    assert not (course / "grader" / "gradebook.db").exists()
    totals = postgres_cluster.query(
        "gradebook",
        "SELECT st.id, sum(coalesce(g.manual_score, g.auto_score, 0)"
        " + coalesce(g.extra_credit, 0))"
        " FROM grade g"
        " JOIN submitted_notebook sn ON g.notebook_id = sn.id"
        " JOIN submitted_assignment sa ON sn.assignment_id = sa.id"
        " JOIN student st ON sa.student_id = st.id"
        " JOIN assignment a ON sa.assignment_id = a.id"
        " WHERE a.name = %s GROUP BY st.id ORDER BY st.id",
        (ASSIGNMENT,),
    )
    csv_totals = {
        row["student_id"]: float(row["score"])
        for row in graded["grades.csv"]
        if row["status"] == "graded"
    }
    in_postgres = {student: float(total) for student, total in totals}
    # the notebook nbgrader could not read was not graded to the end: nothing of it recorded
    assert BROKEN not in in_postgres
    assert in_postgres == csv_totals
    assert sorted(csv_totals) == sorted(s for s in STUDENTS if s != BROKEN)
    cells = postgres_cluster.query(
        "gradebook",
        "SELECT st.id, c.name, coalesce(g.manual_score, g.auto_score, 0)"
        " FROM grade g"
        " JOIN base_cell c ON g.cell_id = c.id"
        " JOIN submitted_notebook sn ON g.notebook_id = sn.id"
        " JOIN submitted_assignment sa ON sn.assignment_id = sa.id"
        " JOIN student st ON sa.student_id = st.id",
    )
    in_postgres = {(student, cell): float(score) for student, cell, score in cells}
    rows = graded["grades-by-question.csv"]
    for row in rows:
        if row["status"] != "graded":
            assert (row["student"], row["score"]) == (BROKEN, "ungraded")
            assert (row["student"], row["grade_id"]) not in in_postgres  # nothing recorded
    scored = {
        (r["student"], r["grade_id"]): float(r["score"]) for r in rows if r["score"] != "ungraded"
    }
    assert len(scored) == (len(STUDENTS) - 1) * len(rows) // len(STUDENTS)
    assert scored == in_postgres


def test_nbgrader_schema_on_postgresql_is_alembic_head(graded, postgres_cluster) -> None:
    """nbgrader made its tables and stamped the alembic revision; alembic itself (its API, in
    this process), reading the server, finds the schema at the newest revision of nbgrader's
    migrations."""
    from alembic.config import Config
    from alembic.runtime.migration import MigrationContext
    from alembic.script import ScriptDirectory
    from sqlalchemy import create_engine

    tables = {
        name
        for (name,) in postgres_cluster.query(
            "gradebook",
            "SELECT table_name FROM information_schema.tables WHERE table_schema = 'public'",
        )
    }
    assert {"alembic_version", "assignment", "student", "grade", "submitted_assignment"} <= tables
    with _temp_alembic_ini(graded["url"]) as ini:
        heads = ScriptDirectory.from_config(Config(ini)).get_heads()
    assert len(heads) == 1, heads
    engine = create_engine(graded["url"])
    try:
        with engine.connect() as connection:
            current = MigrationContext.configure(connection).get_current_heads()
    finally:
        engine.dispose()
    assert current == (heads[0],)
    assert postgres_cluster.query("gradebook", "SELECT version_num FROM alembic_version") == [
        (heads[0],)
    ]


def test_autograde_backs_the_postgresql_gradebook_up_with_pg_dump(graded, postgres_cluster) -> None:
    """Each grading process dumps the gradebook before it grades: each dump restores into an
    empty database with the assignment released before and none of the grades that process
    recorded (at most those the other one had recorded by then)."""
    runs = graded["runs"]["autograde"]
    backups = sorted((graded["course"] / "grader" / "backups").glob("*.dump"))
    assert len(backups) == len(SHARDS), [r.stdout for r in runs]
    for k, (run_, share) in enumerate(zip(runs, SHARDS, strict=True), start=1):
        named = [
            b for b in backups if f"gradebook backed up to grader/backups/{b.name}" in run_.stdout
        ]
        assert len(named) == 1, run_.stdout
        database = f"restored_{k}"
        postgres_cluster.create_database(database)
        postgres_cluster.run_client("pg_restore", f"--dbname={database}", str(named[0]))
        assert postgres_cluster.query(database, "SELECT name FROM assignment") == [(ASSIGNMENT,)]
        assert postgres_cluster.query(database, "SELECT count(*) FROM grade_cells")[0][0] > 0
        students = postgres_cluster.query(
            database, "SELECT student_id FROM submitted_assignment ORDER BY student_id"
        )
        others = {s for other in SHARDS if other != share for s in other if s != BROKEN}
        assert {student for (student,) in students} <= others, (k, students)


def _course_on(url: str, folder: Path):
    """A Course of this repository with gradebook ``url``, its backups under ``folder``."""
    from grader.course import Course, load_config

    config = load_config()
    config.CourseDirectory.db_url = url
    course = Course(config)
    course.grader = folder
    return course


def test_without_pg_dump_or_when_it_fails_the_backup_only_warns(
    postgres_cluster, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """No backup is no reason to stop grading (autograde prints the warning and grades); the
    newest KEEP_BACKUPS dumps are kept."""
    from grader.backups import backup_gradebook

    course = _course_on(postgres_cluster.url("no_such_database"), tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert backup_gradebook(course) is None
    assert "NOT backed up: no pg_dump" in capsys.readouterr().err
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    assert backup_gradebook(course) is None
    error = capsys.readouterr().err
    assert "NOT backed up: pg_dump failed" in error
    assert "no_such_database" in error
    assert not list((tmp_path / "backups").glob("*.dump"))  # no half-written dump left
    course.coursedir.db_url = postgres_cluster.create_database("kept_backups")
    dumps = [backup_gradebook(course) for _ in range(3)]
    assert all(dump is not None and dump.stat().st_size > 0 for dump in dumps)
    monkeypatch.setattr("grader.backups.KEEP_BACKUPS", 2)
    newest = backup_gradebook(course)
    assert sorted((tmp_path / "backups").glob("*.dump")) == [dumps[2], newest]
