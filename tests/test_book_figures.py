"""The book's interactive 3-D figures (book/_ext/figure3d.py), in headless Chromium.

Reads the built book as tests/test_book.py does (``_build/html``, made by ``make book``; another
build with ``SO3_BOOK_HTML=<folder>/_build/html``), serves it on 127.0.0.1 and opens the figure
pages only, in one browser. Each figure draws (a WebGL canvas with content, no console error),
turns when dragged and zooms when scrolled (the camera changes), its slider changes the drawn
data, its static image (for print and readers without JavaScript) is there, and the page fetches
nothing outside the book's folder. The numbers each figure was made from (the page's own code,
SciPy and the book's formulas) are checked against the reference module, ``solutions/``.
On the same load, each figure page gets the checks tests/test_book.py makes of every other page
(Reader.visit: typeset math, images, links, console, solution code, display widths, the phone
layout), which that module leaves to this one. Screenshots: tests/artifacts/figures/<figure>.png.
"""

from __future__ import annotations

import functools
import gzip
import io
import time
from pathlib import Path
from urllib.parse import unquote, urlsplit

import matplotlib.image
import numpy as np
import pytest

from solutions.calculus import compose_covariance_se3
from solutions.se3 import exp_se3, log_se3
from solutions.so3 import exp_so3, log_so3
from tests.test_book import (
    CHROMIUM,
    HTML,
    ROOT,
    Reader,
    figure_pages,
    offline_browser,
    require_build,
    server,
)

pytestmark = pytest.mark.slow

ARTIFACTS = ROOT / "tests" / "artifacts" / "figures"
PAGE_LIMIT = 5_000_000  # bytes: a page, and everything it loads (as a web server sends it, gzip)
ATOL = 2e-5  # the pages round the figures' numbers to 5 decimals
MIN_COLOURS = 50  # in a screenshot of a figure: fewer, and it is blank
WAIT_MS = 10_000  # for a figure to follow the mouse or its slider (the checks then tell)
FIGURES = {  # page: the ids of its figures (figure3d-<name>)
    "book/rodrigues.html": ["rodrigues-frame"],
    "book/se3-exponential.html": ["screw-motion"],
    "book/logarithm.html": ["rotation-ball"],
    "book/se3-logarithm.html": ["twists-at-pi"],
    "book/calculus.html": ["banana"],
}
_ = server  # the module-scoped fixture of tests/test_book.py: the built book on 127.0.0.1


def xyz(trace: dict) -> np.ndarray:
    """The points of a trace, (n, 3); null (a gap) as NaN."""
    return np.array([trace[c] for c in "xyz"], dtype=float).T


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

# the state of a figure: the fields asked for (the figure's spec and drawn data are large)
FIGURE_STATE_JS = """
([id, fields]) => {
  const figure = document.getElementById(id);
  const gd = figure.querySelector('.figure3d-plot');
  const slider = gd._fullLayout.sliders[0];
  const state = {
    drawn: () => figure.classList.contains('figure3d-drawn'),
    canvas: () => {
      const canvas = gd.querySelector('canvas');
      return canvas ? [canvas.width, canvas.height] : null;
    },
    eye: () => {
      const eye = gd._fullLayout.scene._scene.getCamera().eye;  // the live camera
      return [eye.x, eye.y, eye.z];
    },
    active: () => slider.active,
    steps: () => slider.steps.length,
    data: () => gd.data.map(
      t => [Array.from(t.x || []), Array.from(t.y || []), Array.from(t.z || [])]),
    spec: () => JSON.parse(figure.querySelector('script.figure3d-spec').textContent),
  };
  return Object.fromEntries(fields.map(f => [f, state[f]()]));
}
"""

# Waits (up to `ms`) until the live camera differs from `eye` (its distance from the origin, if
# `radial`) and was the same on two frames running; returns nothing (the test reads the camera).
CAMERA_MOVED_JS = """
async ([id, eye, radial, ms]) => {
  const gd = document.getElementById(id).querySelector('.figure3d-plot');
  const now = () => {
    const e = gd._fullLayout.scene._scene.getCamera().eye;
    return [e.x, e.y, e.z];
  };
  const norm = v => Math.hypot(...v);
  const moved = v => radial ? Math.abs(norm(v) - norm(eye)) > 1e-3 * norm(eye)
                            : v.some((x, i) => Math.abs(x - eye[i]) > 1e-3);
  const until = performance.now() + ms;
  let last = null;
  while (performance.now() < until) {
    await new Promise(done => requestAnimationFrame(done));
    const seen = now();
    if (moved(seen) && last && seen.every((x, i) => x === last[i])) return;
    last = seen;
  }
}
"""

# Waits (up to `ms`) until the slider is off step `start` and the drawn traces are those of the
# frame of its step (plotly's copy of the spec's frames), on two frames running.
SLIDER_MOVED_JS = """
async ([id, start, ms]) => {
  const gd = document.getElementById(id).querySelector('.figure3d-plot');
  const same = (a, b) => a.length === b.length && a.every(
    (x, i) => x === b[i] || (x == null && b[i] == null) || Math.abs(x - b[i]) < 1e-9);
  const shown = () => {
    const active = gd._fullLayout.sliders[0].active;
    const frame = gd._transitionData._frames[active];
    return active !== start && Boolean(frame) && frame.traces.every(
      (index, k) => ['x', 'y', 'z'].every(
        c => same(Array.from(gd.data[index][c] || []), frame.data[k][c] || [])));
  };
  const until = performance.now() + ms;
  let before = false;
  while (performance.now() < until) {
    await new Promise(done => requestAnimationFrame(done));
    const now = shown();
    if (now && before) return;
    before = now;
  }
}
"""

STATIC_JS = """
(id) => {
  const figure = document.getElementById(id);
  const img = figure.querySelector('img.figure3d-static');
  const plot = figure.querySelector('.figure3d-plot');
  return {alt: img.alt, loaded: img.complete && img.naturalWidth > 0,
          img: getComputedStyle(img).display, plot: getComputedStyle(plot).display,
          caption: figure.querySelector('figcaption').textContent,
          label: plot.getAttribute('aria-label')};
}
"""


def distinct_colours(png: bytes) -> int:
    pixels = matplotlib.image.imread(io.BytesIO(png), format="png")
    return len(np.unique((pixels[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0))


def test_figure_pages_load_plotly_and_only_they(server: str) -> None:
    """plotly.js is served from the book, is the pinned package's file, and only the figure
    pages load it; each figure page, and what it loads as sent compressed, is under 5 MB."""
    require_build()
    served = HTML / "_static" / "plotly.min.js"
    pinned = Path(__import__("plotly").__file__).parent / "package_data" / "plotly.min.js"
    assert served.read_bytes() == pinned.read_bytes()
    for path in HTML.rglob("*.html"):
        rel = path.relative_to(HTML).as_posix()
        if "_static" in rel:
            continue
        text = path.read_text(errors="replace")
        assert ("plotly.min.js" in text) == ('class="figure3d"' in text), rel
        assert ('class="figure3d"' in text) == (rel in FIGURES), rel


def test_figures_in_headless_chromium(server: str) -> None:
    """Each figure page, once: its figures (check_figure), then the checks of every page of
    tests/test_book.py (Reader.visit, which leaves these pages to this test), its weight, and
    nothing requested outside the book nor failed."""
    assert CHROMIUM.is_file(), "Debian chromium is missing: run make debs"
    require_build()
    assert sorted(FIGURES) == figure_pages(), "FIGURES: not the pages with a figure"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    problems: list[str] = []
    with offline_browser("figures-chromium-") as (context, requests):
        reader = Reader(context, server)
        for rel, names in FIGURES.items():
            first = len(requests)

            def figures(rel: str = rel, names: list[str] = names) -> list[str]:
                return [p for name in names for p in check_figure(reader.page, rel, name)]

            problems.extend(reader.visit(rel, figures))
            problems.extend(page_weight(rel, requests[first:], server))
    outside = sorted({u for u in requests if not u.startswith(server)} - {"about:blank"})
    problems.extend(f"request outside the book: {u}" for u in outside if not u.startswith("data:"))
    problems.extend(reader.failed())
    assert not problems, "\n".join(problems[:40])


@functools.cache
def gzip_size(path: Path) -> int:
    """The size of `path` as a web server sends it compressed (gzip, level 6): once a file
    (plotly.js and MathJax are loaded by every figure page)."""
    return len(gzip.compress(path.read_bytes(), 6))


def page_weight(rel: str, urls: list[str], server: str) -> list[str]:
    """The page's HTML and everything it loaded, in bytes gzip-compressed, under PAGE_LIMIT."""
    files = {HTML / unquote(urlsplit(u).path).lstrip("/") for u in urls if u.startswith(server)}
    files = {f for f in files if f.is_file()}
    raw = sum(f.stat().st_size for f in files)
    sent = sum(gzip_size(f) for f in files)
    print(f"{rel}: html {(HTML / rel).stat().st_size} B, loads {raw} B ({sent} B gzip)")
    problems = []
    if (HTML / rel).stat().st_size >= PAGE_LIMIT:
        problems.append(f"{rel}: the page is {(HTML / rel).stat().st_size} bytes")
    if sent >= PAGE_LIMIT:
        problems.append(f"{rel}: loads {sent} bytes compressed ({raw} raw)")
    return problems


def check_figure(page: object, rel: str, name: str) -> list[str]:
    fid = f"figure3d-{name}"
    where = f"{rel}#{fid}"
    page.wait_for_selector(f"#{fid}.figure3d-drawn", timeout=60_000)
    plot = page.locator(f"#{fid} .figure3d-plot")
    plot.scroll_into_view_if_needed()
    problems = []
    before = page.evaluate(FIGURE_STATE_JS, [fid, ["canvas", "eye", "active", "steps", "spec"]])
    if not before["canvas"] or min(before["canvas"]) < 100:
        problems.append(f"{where}: no canvas drawn ({before['canvas']})")
    colours = drawn_colours(page, plot, ARTIFACTS / f"{name}.png")
    if colours < MIN_COLOURS:
        problems.append(f"{where}: the figure is blank ({colours} colours)")
    try:
        CHECKS[name](before["spec"])
    except AssertionError as error:
        problems.append(f"{where}: the figure's numbers disagree with solutions/: {error!r}")
    static = page.evaluate(STATIC_JS, fid)
    if not (static["loaded"] and static["alt"] and static["alt"] == static["label"]):
        problems.append(f"{where}: static image or alt text missing: {static}")
    if static["img"] != "none" or static["plot"] == "none" or len(static["caption"]) < 40:
        problems.append(f"{where}: on screen, the plot shows and the static image does not")

    # drag to turn: the camera moves
    box = plot.bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] * 0.45
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 150, cy + 40)  # one step: each redraws the scene, in software
    page.mouse.up()
    page.evaluate(CAMERA_MOVED_JS, [fid, before["eye"], False, WAIT_MS])
    turned = page.evaluate(FIGURE_STATE_JS, [fid, ["eye"]])
    if np.allclose(turned["eye"], before["eye"], atol=1e-3):
        problems.append(f"{where}: dragging did not turn the figure (eye {turned['eye']})")
    # scroll to zoom: the camera's distance changes
    page.mouse.wheel(0, -400)
    page.evaluate(CAMERA_MOVED_JS, [fid, turned["eye"], True, WAIT_MS])
    zoomed = page.evaluate(FIGURE_STATE_JS, [fid, ["eye", "data"]])
    if np.isclose(np.linalg.norm(zoomed["eye"]), np.linalg.norm(turned["eye"]), rtol=1e-3):
        problems.append(f"{where}: scrolling did not zoom (eye {zoomed['eye']})")

    # the slider: a click on its rail moves it to another step, and the drawn data change
    rail = page.locator(f"#{fid} .slider-rail-rect").bounding_box()
    target = 0.9 if before["active"] < before["steps"] / 2 else 0.1
    page.mouse.click(rail["x"] + target * rail["width"], rail["y"] + rail["height"] / 2)
    page.evaluate(SLIDER_MOVED_JS, [fid, before["active"], WAIT_MS])
    moved = page.evaluate(FIGURE_STATE_JS, [fid, ["active", "data"]])
    if moved["active"] == before["active"]:
        problems.append(f"{where}: the slider did not move (step {moved['active']})")
    elif moved["data"] == zoomed["data"]:
        problems.append(f"{where}: the slider moved but the figure's data did not change")
    else:
        step = before["spec"]["frames"][moved["active"]]
        for index, trace in zip(step["traces"], step["data"], strict=True):
            shown = np.array(moved["data"][index], dtype=float)
            if not np.allclose(shown, xyz(trace).T, equal_nan=True):
                problems.append(f"{where}: trace {index} is not the slider's frame")

    # printed: the static image instead of the canvas
    page.emulate_media(media="print")
    printed = page.evaluate(STATIC_JS, fid)
    page.emulate_media(media="screen")
    if printed["img"] == "none" or printed["plot"] != "none":
        problems.append(f"{where}: printed, the static image does not replace the plot")
    page.mouse.move(0, 0)  # off the figure: no hover label left on the page
    return problems


def drawn_colours(page: object, plot: object, path: Path, timeout: float = 10.0) -> int:
    """The distinct colours of a screenshot of the plot (saved to `path`), taken again until
    there are MIN_COLOURS or `timeout` seconds have passed (the scene's first frames)."""
    deadline = time.monotonic() + timeout
    while True:
        colours = distinct_colours(plot.screenshot(path=str(path)))
        if colours >= MIN_COLOURS or time.monotonic() > deadline:
            return colours
        page.wait_for_timeout(200)
