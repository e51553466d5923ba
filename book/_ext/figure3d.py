"""The book's interactive 3-D figures: a Sphinx extension, and the helper the pages' cells call.

A figure is a plotly figure made by a code cell of its page. :func:`interactive_figure` turns
it into one HTML output: a ``<figure class="figure3d">`` holding the figure's JSON (data,
layout, the frames of its slider), a static PNG of its first frame drawn by matplotlib (what a
reader without JavaScript, or a printed page, sees), its alt text and its caption. The book's
``_static/figure3d.js`` draws it with plotly.js (``Plotly.newPlot``, then ``Plotly.addFrames``):
the reader drags to turn and scrolls to zoom, and the slider steps through the precomputed
frames, all without a kernel.

As a Sphinx extension (``sphinx.local_extensions`` in ``_config.yml``), this serves plotly.js
from the book itself: ``_static/plotly.min.js`` is copied from the pinned ``plotly`` package
when the build finishes, and only the pages that hold a figure load it (with ``figure3d.js``
and ``figure3d.css``). Nothing is fetched from a network, and no require.js is involved: the
cell's output is plain HTML (not plotly's ``application/vnd.plotly.v1+json`` mime type, which
myst-nb does not render), and plotly.js is an ordinary script of the page.

The cells import this file (``sys.path``: the page's folder, ``book/``, plus ``_ext``). The
execution cache keys a page on its cells' code, not on this file: after a change here, rebuild
the figure pages from scratch (``make book-clean``).
"""

from __future__ import annotations

import base64
import html
import io
import json
import shutil
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

PLOTLY_JS = "plotly.min.js"  # in the build's _static
ASSETS = ("figure3d.js", "figure3d.css")  # book/_static
MARKER = 'class="figure3d"'  # the HTML of a page with a figure contains it
DECIMALS = 5  # the figures' coordinates are rounded to this many decimals in the page
HINT = "Drag to turn, scroll to zoom, double-click to reset the view."


# --------------------------------------------------------------------------- the cells' helper


def _plain(value: Any) -> Any:
    """The figure's JSON with arrays as lists of numbers rounded to ``DECIMALS`` and NaN as null
    (plotly writes numpy arrays as base64 typed arrays, ``{"dtype", "bdata", "shape"}``)."""
    if isinstance(value, dict) and set(value) <= {"dtype", "bdata", "shape"} and "bdata" in value:
        array = np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
        if "shape" in value:
            array = array.reshape([int(n) for n in str(value["shape"]).split(",")])
        return _plain(array)
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":  # NaN (a gap in a line) becomes null
            rounded = np.round(value, DECIMALS).astype(object)
            rounded[np.isnan(value)] = None
            return rounded.tolist()
        return value.tolist()
    if isinstance(value, (float, np.floating)):
        return None if np.isnan(value) else round(float(value), DECIMALS)
    if isinstance(value, np.integer):
        return int(value)
    return value


def slider_frames(
    fig: Any,
    frames: list[list[dict[str, Any]]],
    labels: list[str],
    *,
    traces: list[int],
    prefix: str,
    active: int = 0,
) -> None:
    """Add to ``fig`` one frame per slider step and the slider that shows them.

    ``frames[k]`` holds the new data (``x``, ``y``, ``z``, ...) of the 3-D scatter traces
    ``traces`` at step ``k``; the figure's own data must be that of step ``active``. The slider
    animates to a frame with no transition (a 3-D scene is redrawn): no kernel is needed.
    """
    import plotly.graph_objects as go

    if len(frames) != len(labels) or not frames:
        raise ValueError(f"{len(frames)} frames for {len(labels)} slider labels")
    if any(len(frame) != len(traces) for frame in frames):
        raise ValueError(f"every frame must update the {len(traces)} traces {traces}")
    fig.frames = [
        go.Frame(name=str(k), data=[{"type": "scatter3d", **d} for d in frame], traces=traces)
        for k, frame in enumerate(frames)
    ]
    step_args = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}
    step_args["transition"] = {"duration": 0}
    steps = [
        {"label": label, "method": "animate", "args": [[str(k)], step_args]}
        for k, label in enumerate(labels)
    ]
    slider = {"active": active, "steps": steps, "pad": {"t": 10, "b": 10}}
    slider["currentvalue"] = {"prefix": prefix, "font": {"size": 14}}
    fig.update_layout(sliders=[slider])


def _static_png(spec: dict[str, Any], title: str) -> str:
    """A PNG (base64) of the figure's first frame, drawn by matplotlib from its 3-D scatter
    traces, seen from the figure's camera: what shows where no script runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6.4, 4.8), dpi=90)
    ax = fig.add_subplot(projection="3d")
    dashes = {"dash": "--", "dot": ":", "dashdot": "-."}
    for k, trace in enumerate(spec["data"]):
        if trace.get("type") != "scatter3d":
            raise ValueError(f"trace {k}: only scatter3d traces are drawn, not {trace.get('type')}")
        x, y, z = (np.asarray(trace[c], dtype=float) for c in "xyz")
        mode = trace.get("mode", "lines+markers")
        line, marker = trace.get("line", {}), trace.get("marker", {})
        label = trace.get("name") if trace.get("showlegend", True) else None
        if "lines" in mode:
            style = dashes.get(line.get("dash"), "-")
            color = line.get("color", f"C{k % 10}")
            ax.plot(x, y, z, style, color=color, lw=line.get("width", 2) * 0.7, label=label)
            label = None
        if "markers" in mode:
            color = marker.get("color", f"C{k % 10}")
            size = np.asarray(marker.get("size", 6), dtype=float)  # one, or one per point
            alpha = marker.get("opacity", trace.get("opacity", 1.0))
            ax.scatter(x, y, z, s=size**2 * 0.5, color=color, alpha=alpha, label=label)
    scene = spec["layout"].get("scene", {})
    eye = scene.get("camera", {}).get("eye", {"x": 1.25, "y": 1.25, "z": 1.25})
    elevation = np.degrees(np.arctan2(eye["z"], np.hypot(eye["x"], eye["y"])))
    ax.view_init(elev=elevation, azim=np.degrees(np.arctan2(eye["y"], eye["x"])))
    for c in "xyz":
        axis = scene.get(f"{c}axis", {})
        if "range" in axis:
            getattr(ax, f"set_{c}lim")(axis["range"])
        getattr(ax, f"set_{c}label")(axis.get("title", {}).get("text", c))
    if scene.get("aspectmode") in ("data", "cube"):
        spans = [np.ptp(getattr(ax, f"get_{c}lim")()) for c in "xyz"]
        ax.set_box_aspect(spans if scene["aspectmode"] == "data" else (1, 1, 1))
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode()


def interactive_figure(
    fig: Any, *, name: str, alt: str, caption: str, meta: dict[str, Any] | None = None
) -> Any:
    """The HTML output of an interactive 3-D figure (``IPython.display.HTML``).

    ``name`` is the figure's id on the page, ``alt`` its alt text (on the plot and the static
    image), ``caption`` its caption (plain text). ``meta`` (numbers the figure was made from)
    goes into ``layout.meta``, where the tests read it to check the figure.
    """
    from IPython.display import HTML

    if not (name and alt and caption):
        raise ValueError("a figure needs a name, alt text and a caption")
    if meta is not None:
        fig.update_layout(meta=meta)
    spec = _plain(fig.to_dict())
    spec.setdefault("frames", [])
    spec["config"] = {"responsive": True, "displaylogo": False, "scrollZoom": True}
    title = spec["layout"].get("title", {}).get("text", "")
    png = _static_png(spec, title)
    payload = json.dumps(spec, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    alt_attr = html.escape(alt, quote=True)
    height = int(spec["layout"].get("height") or 520)
    return HTML(
        f'<figure class="figure3d" id="figure3d-{html.escape(name, quote=True)}">\n'
        f'<div class="figure3d-box">'
        f'<div class="figure3d-plot" role="img" aria-label="{alt_attr}" '
        f'style="height: {height}px"></div>'
        f'<img class="figure3d-static" alt="{alt_attr}" src="data:image/png;base64,{png}">'
        f"</div>\n"
        f'<script type="application/json" class="figure3d-spec">{payload}</script>\n'
        f"<figcaption>{html.escape(caption)} "
        f'<span class="figure3d-hint">{HINT}</span></figcaption>\n'
        f"</figure>"
    )


# --------------------------------------------------------------------------- the extension


def _page_assets(app: Any, pagename: str, templatename: str, context: dict, doctree: Any) -> None:
    """plotly.js, figure3d.js and figure3d.css on the pages that hold a figure, only."""
    if MARKER not in context.get("body", ""):
        return
    app.add_js_file(PLOTLY_JS, priority=600)
    app.add_js_file(ASSETS[0], priority=601)
    app.add_css_file(ASSETS[1])


def _copy_plotly(app: Any, exception: Exception | None) -> None:
    """Copy plotly.min.js of the pinned plotly package into the build's _static."""
    if exception is not None or app.builder.format != "html":
        return
    source = resources.files("plotly") / "package_data" / PLOTLY_JS
    target = Path(app.outdir) / "_static" / PLOTLY_JS
    target.parent.mkdir(parents=True, exist_ok=True)
    with resources.as_file(source) as path:
        if not target.is_file() or target.stat().st_size != path.stat().st_size:
            shutil.copyfile(path, target)


def setup(app: Any) -> dict[str, Any]:
    app.connect("html-page-context", _page_assets)
    app.connect("build-finished", _copy_plotly)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
