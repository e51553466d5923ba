"""The book's interactive 3-D figures (book/_ext/figure3d.py), in the built book.

Reads the built book as tests/test_book.py does (``_build/html``, made by ``make book``; another
build with ``SO3_BOOK_HTML=<folder>/_build/html``). The pages with a figure are those of
FIGURES, with those figures; the numbers each figure was made from (the page's own code, SciPy
and the book's formulas), as its page's script hands them to plotly.js, are checked against the
reference module, ``solutions/``; plotly.js is served from the book and only the figure pages
load it. The figures in a browser (each draws, turns when dragged, zooms when scrolled, its
slider changes it, its static image is there, its page loads under 5 MB and nothing from
outside the book; screenshots in tests/artifacts/figures/) are checked by the browser test of
tests/test_book.py, on the one load of their page that checks everything else of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solutions.calculus import compose_covariance_se3
from solutions.se3 import exp_se3, log_se3
from solutions.so3 import exp_so3, log_so3
from tests.test_book import FIGURE_MARKER, HTML, figure_spec, page_figures, require_build, xyz

pytestmark = pytest.mark.slow

ATOL = 2e-5  # the pages round the figures' numbers to 5 decimals
FIGURES = {  # page: the ids of its figures (figure3d-<name>)
    "book/rodrigues.html": ["rodrigues-frame"],
    "book/se3-exponential.html": ["screw-motion"],
    "book/logarithm.html": ["rotation-ball"],
    "book/se3-logarithm.html": ["twists-at-pi"],
    "book/calculus.html": ["banana"],
}


def frame_data(spec: dict, k: int) -> list[dict]:
    return spec["frames"][k]["data"]


def check_rodrigues_frame(spec: dict) -> None:
    meta = spec["layout"]["meta"]
    omega, angles = np.array(meta["omega"]), np.array(meta["angles"])
    assert np.isclose(np.linalg.norm(omega), 1.0, atol=1e-5) and len(angles) == len(spec["frames"])
    for k, angle in enumerate(angles):
        R = exp_so3(angle * omega)
        for i, trace in enumerate(frame_data(spec, k)):
            assert np.allclose(xyz(trace), [np.zeros(3), R[:, i]], atol=ATOL), (k, i)


def check_screw_motion(spec: dict) -> None:
    meta = spec["layout"]["meta"]
    x0, ts = np.array(meta["x0"]), np.array(meta["ts"])
    for k, (xi, h) in enumerate(zip(np.array(meta["twists"]), meta["pitches"], strict=True)):
        v, w = xi[:3], xi[3:]
        assert np.isclose(w @ v / (w @ w), h, atol=1e-4)  # the slider's pitch is the twist's
        path = (exp_se3(ts[:, None] * xi) @ np.r_[x0, 1.0])[:, :3]
        data = frame_data(spec, k)
        assert np.allclose(xyz(data[0]), path, atol=ATOL), k
        assert np.allclose(xyz(data[1])[-1], path[-1], atol=ATOL)  # Chasles' translation ends there
        T = exp_se3(xi)
        for i in range(3):
            assert np.allclose(xyz(data[2 + i]), [T[:3, 3], T[:3, 3] + 0.5 * T[:3, i]], atol=ATOL)


def check_rotation_ball(spec: dict) -> None:
    meta = spec["layout"]["meta"]
    start, turn = np.array(meta["start"]), np.array(meta["turn"])

    def rotation(s: float) -> np.ndarray:
        return exp_so3(start) @ exp_so3(s * turn)

    path = np.vstack([xyz(spec["data"][1]), xyz(spec["data"][2])])
    expected = np.array([log_so3(rotation(s)) for s in meta["path_s"]])
    assert np.allclose(path, expected, atol=ATOL)
    assert np.all(np.linalg.norm(expected, axis=1) <= np.pi)
    exit_point = xyz(spec["data"][3])
    assert np.allclose(exit_point[0], -exit_point[1], atol=ATOL)
    assert np.isclose(np.linalg.norm(exit_point[0]), np.pi, atol=ATOL)
    for k, s in enumerate(meta["slider_s"]):
        R, w = rotation(s), log_so3(rotation(s))
        data = frame_data(spec, k)
        assert np.allclose(xyz(data[0])[0], w, atol=ATOL), k
        for i in range(3):
            assert np.allclose(xyz(data[1 + i]), [w, w + 0.6 * R[:, i]], atol=ATOL)


def check_twists_at_pi(spec: dict) -> None:
    meta = spec["layout"]["meta"]
    twists, ts, T = np.array(meta["twists"]), np.array(meta["ts"]), np.array(meta["T"])
    assert np.isclose(np.linalg.norm(twists[0, 3:]), np.pi, atol=1e-5)
    assert np.allclose(exp_se3(twists[0]), T, atol=ATOL)
    assert np.allclose(exp_se3(twists[1]), T, atol=ATOL)  # the second twist: the same motion
    assert np.linalg.norm(exp_se3(twists[2])[:3, 3] - T[:3, 3]) > 0.1  # (-v, -w): another one
    logarithm = log_se3(T)
    assert min(np.abs(logarithm - twists[0]).max(), np.abs(logarithm - twists[1]).max()) < 1e-4
    for i in range(3):
        path = exp_se3(ts[:, None] * twists[i])[:, :3, 3]
        assert np.allclose(xyz(spec["data"][1 + i]), path, atol=ATOL), i
    for k, t in enumerate(ts):
        origins = exp_se3(t * twists)[:, :3, 3]
        assert np.allclose(xyz(frame_data(spec, k)[0]), origins, atol=ATOL), k


def check_banana(spec: dict) -> None:
    meta = spec["layout"]["meta"]
    step = np.eye(4)
    step[0, 3] = meta["length"]
    cov_step = np.diag(np.array(meta["sigma"]) ** 2)
    mean, cov = np.eye(4), np.zeros((6, 6))
    k = 0
    for n in range(1, max(meta["steps"]) + 1):
        mean, cov = compose_covariance_se3(mean, cov, step, cov_step)
        if n not in meta["steps"]:
            continue
        assert np.allclose(meta["means"][k], mean, atol=ATOL)
        assert np.allclose(meta["covs"][k], cov, rtol=1e-3, atol=1e-5), n
        data = frame_data(spec, k)
        assert np.allclose(xyz(data[3])[0], mean[:3, 3] * [1, 1, 0], atol=ATOL)
        # the red ellipse: 3 sigma of the position covariance R S_vv R^T in x-y
        cov_xy = (mean[:3, :3] @ cov[:3, :3] @ mean[:3, :3].T)[:2, :2]
        d = xyz(data[2])[:, :2] - mean[:2, 3]
        radius2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov_xy), d)
        assert np.allclose(radius2, 9.0, rtol=2e-2), n
        k += 1
    assert k == len(meta["steps"]) == len(spec["frames"])


CHECKS = {
    "rodrigues-frame": check_rodrigues_frame,
    "screw-motion": check_screw_motion,
    "rotation-ball": check_rotation_ball,
    "twists-at-pi": check_twists_at_pi,
    "banana": check_banana,
}


def test_figure_pages_load_plotly_and_only_they() -> None:
    """plotly.js is served from the book, is the pinned package's file, and only the figure
    pages load it (what each loads, compressed, is under 5 MB: the browser test's page_weight)."""
    require_build()
    served = HTML / "_static" / "plotly.min.js"
    pinned = Path(__import__("plotly").__file__).parent / "package_data" / "plotly.min.js"
    assert served.read_bytes() == pinned.read_bytes()
    for path in HTML.rglob("*.html"):
        rel = path.relative_to(HTML).as_posix()
        if "_static" in rel:
            continue
        text = path.read_text(errors="replace")
        assert ("plotly.min.js" in text) == (FIGURE_MARKER in text), rel
        assert (FIGURE_MARKER in text) == (rel in FIGURES), rel


def test_the_figure_pages_are_those_of_figures() -> None:
    """The built pages with an interactive figure, and their figures, are those of FIGURES (the
    browser test of tests/test_book.py checks each figure of every page that has one)."""
    require_build()
    assert page_figures() == FIGURES, "FIGURES: not the pages with a figure, or their figures"
    assert sorted(CHECKS) == sorted(name for names in FIGURES.values() for name in names)


@pytest.mark.parametrize(
    ("rel", "name"), [(rel, name) for rel, names in FIGURES.items() for name in names]
)
def test_the_numbers_of_a_figure_agree_with_solutions(rel: str, name: str) -> None:
    """The figure's data, layout metadata and slider frames, as the page holds them for its
    script (``script.figure3d-spec``), are what the reference module computes."""
    require_build()
    CHECKS[name](figure_spec(rel, name))
