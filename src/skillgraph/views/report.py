"""A run report: one self-contained HTML page per bag, readable offline on the robot.

    skillgraph-bag report recordings/runs/RUN/bag --out recordings/runs/RUN/report
    skillgraph run --task ABCD --record --report        # the same, next to the bag

The page (``index.html``, nothing fetched from the network: the video is embedded as a data
URI and plotly.js is inlined once) holds:

* the video of the static camera with the overlay of ``skillgraph-bag video``;
* the skill timeline (from ``/sequencer/progress``): when each skill ran and how it ended,
  as a chart and a table;
* the end-effector trajectory in 3D (``/ee_pose``) against the executor's pose targets
  (``/skill/pose_target``), interactive;
* the refiner's parameter deltas over time (``/skill/param_delta``), one line per field
  (mean over the mixture's components);
* what every node rejected or dropped (the run's ``faults.json``, when the bag sits in a run
  folder) and the bag's metadata (topics, counts, duration, custom data).

The plots are plotly figures drawn by plotly.js's own *gl3d* partial bundle (scatter and
scatter3d; ``assets/plotly-gl3d.min.js``, 1.8 MB) instead of the full 4.8 MB one that the
``plotly`` package inlines: in headless Chromium the full bundle's parse alone took ~1.1 s of
a 2.1 s load. The bundle's SHA-256 is checked before it is inlined.

Sections whose topics the bag lacks say so instead of failing: a SAC-Q bag has no skill
timeline. A bag without the video topic is refused, as ``skillgraph-bag video`` refuses it.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skillgraph.bags.rosbag import bag_custom_data, read_bag
from skillgraph.errors import AssetError
from skillgraph.views.video import VIDEO_TOPICS, VideoResult, progress_records, write_video
from skillgraph.wire import topics as tn
from skillgraph.wire.stamp_join import time_ns

if TYPE_CHECKING:
    import plotly.graph_objects as go

__all__ = ["PLOTLY_BUNDLE", "ReportResult", "plotly_bundle", "write_report"]

PAGE_TOPICS = (tn.SEQUENCER_PROGRESS, tn.EE_POSE, tn.POSE_TARGET, tn.PARAM_DELTA)

# npm package plotly.js-gl3d-dist-min 4.1.1, file plotly-gl3d.min.js (MIT; assets/README.md says how to update).
PLOTLY_BUNDLE = Path(__file__).with_name("assets") / "plotly-gl3d.min.js"
PLOTLY_BUNDLE_VERSION = "4.1.1"
PLOTLY_BUNDLE_SHA256 = "aab04dcd9c103a92b18723f8c837712fe820f325d0bcd2421e415e8124a75b9f"


@dataclass
class ReportResult:
    path: Path
    sections: dict[str, bool]  # section -> whether the bag had its data
    video_frames: int


def _segments(progress: Iterable[tuple[int, Any]]) -> list[dict[str, Any]]:
    """Skill segments (skill, start s, end s, result, entry: the last step of its entry move in s,
    None without one) from the sequencer's progress messages."""
    segs: list[dict[str, Any]] = []
    for stamp, v in progress_records(progress):
        t = stamp / 1e9
        if v.get("ended"):
            skill, _, result = v["ended"].partition(":")
            for s in reversed(segs):
                if s["skill"] == skill and s["result"] is None:
                    s["end"], s["result"] = t, result
                    break
        active = v.get("active", "")
        if active and (not segs or segs[-1]["skill"] != active or segs[-1]["result"] is not None):
            segs.append({"skill": active, "start": t, "end": t, "result": None, "entry": None})
        elif active and segs:
            segs[-1]["end"] = t
        if active and v.get("entering") == "1":
            segs[-1]["entry"] = t
    return segs


def _positions(msgs: Sequence[tuple[int, Any]]) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([time_ns(m.header.stamp) / 1e9 for _, m in msgs])
    xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in msgs])
    return t, xyz.reshape(-1, 3)


def _deltas(msgs: Iterable[tuple[int, Any]]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    from skillgraph.errors import DeltaError
    from skillgraph.skills.refinement import FIELDS, N_FIELDS
    from skillgraph.wire.delta import read_delta

    ts, rows = [], []
    for _, m in msgs:
        try:
            _, stamp, data = read_delta(m)
        except DeltaError:
            continue  # a malformed or foreign delta: the nodes counted it; it is not the run's
        ts.append(stamp / 1e9)
        rows.append(np.asarray(data).reshape(-1, N_FIELDS).mean(0))
    return np.array(ts), np.array(rows).reshape(-1, N_FIELDS), list(FIELDS)


def plotly_bundle(path: Path | None = None) -> str:
    """The vendored plotly.js bundle's text (``path``, default :data:`PLOTLY_BUNDLE`), after checking
    that it is the recorded file and that the ``plotly`` package writes figures for its version."""
    from plotly.offline import get_plotlyjs_version

    path = PLOTLY_BUNDLE if path is None else path
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise AssetError(f"{path}: the report's plotly.js bundle cannot be read ({exc}); reinstall skillgraph") from exc
    digest = hashlib.sha256(data).hexdigest()
    if digest != PLOTLY_BUNDLE_SHA256:
        raise AssetError(f"{path}: SHA-256 {digest} is not the recorded plotly.js {PLOTLY_BUNDLE_VERSION} "
                         f"gl3d bundle's ({PLOTLY_BUNDLE_SHA256}); the file is damaged or was replaced: "
                         "reinstall skillgraph")
    if get_plotlyjs_version() != PLOTLY_BUNDLE_VERSION:
        raise AssetError(f"{path}: the plotly package installed writes figures for plotly.js {get_plotlyjs_version()}, "
                         f"the bundle is {PLOTLY_BUNDLE_VERSION}: install the pinned plotly (pyproject.toml)")
    return data.decode()


def _figure_html(fig: go.Figure) -> str:
    # The bundle is inlined once in the page's head; each figure is a div and its newPlot call.
    text: str = fig.to_html(full_html=False, include_plotlyjs=False, config={"displaylogo": False, "responsive": True})
    return text


def _table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _metadata(bag: Path) -> tuple[list[list[object]], dict[str, object]]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        rows = [[c.topic, c.msgtype, c.msgcount] for c in sorted(reader.connections, key=lambda c: c.topic)]
        duration = reader.duration / 1e9 if reader.message_count else 0.0
    return rows, {"duration_s": round(duration, 3), **bag_custom_data(bag)}


def _timeline_figure(segs: Sequence[dict[str, Any]]) -> go.Figure:
    import plotly.graph_objects as go

    colour = {"success": "#2e8b57", "failure": "#c0392b", None: "#7f8c8d"}
    # A thick line per skill segment (the gl3d bundle has no bar trace): start, middle, end
    # points so hovering anywhere along it shows the segment.
    fig = go.Figure([go.Scatter(x=[s["start"], (s["start"] + s["end"]) / 2, max(s["end"], s["start"] + 1e-3)],
                                y=[s["skill"]] * 3, mode="lines",
                                line={"width": 18, "color": colour.get(s["result"], "#7f8c8d")},
                                name=f"{s['skill']}: {s['result'] or 'running'}", hoverinfo="text",
                                text=f"{s['skill']} {s['start']:.2f}-{s['end']:.2f} s: {s['result']}")
                     for s in segs])
    rows = list(dict.fromkeys(s["skill"] for s in segs))
    fig.update_layout(title="skills over simulated time (green: success, red: failure, grey: running)",
                      xaxis_title="time (s)", height=150 + 30 * len(rows), showlegend=False,
                      yaxis={"type": "category", "categoryorder": "array", "categoryarray": rows[::-1]})
    return fig


def _trajectory_figure(ee_msgs: Sequence[tuple[int, Any]], target_msgs: Sequence[tuple[int, Any]]) -> go.Figure:
    import plotly.graph_objects as go

    _, ee = _positions(ee_msgs)
    traces = [go.Scatter3d(x=ee[:, 0], y=ee[:, 1], z=ee[:, 2], mode="lines", name="end effector (/ee_pose)",
                           line={"width": 4, "color": "#1f77b4"})]
    if target_msgs:
        _, tg = _positions(target_msgs)
        traces.append(go.Scatter3d(x=tg[:, 0], y=tg[:, 1], z=tg[:, 2], mode="markers", name="pose targets",
                                   marker={"size": 2, "color": "#ff7f0e"}))
    fig = go.Figure(traces)
    # The default camera sits so close that the data-scaled box is cut off at the bottom.
    fig.update_layout(title="end-effector trajectory against the pose targets (base frame, m)", height=560,
                      margin={"l": 0, "r": 0, "b": 0}, legend={"x": 0, "y": 1},
                      scene={"aspectmode": "data", "xaxis_title": "x", "yaxis_title": "y", "zaxis_title": "z",
                             "camera": {"eye": {"x": 1.9, "y": 1.9, "z": 1.3}}})
    return fig


def _deltas_figure(t: np.ndarray, d: np.ndarray, fields: Sequence[str]) -> go.Figure:
    import plotly.graph_objects as go

    fig = go.Figure([go.Scatter(x=t, y=d[:, i], mode="lines+markers", name=f) for i, f in enumerate(fields)])
    fig.update_layout(title="refiner's parameter deltas (mean over components)", xaxis_title="time (s)",
                      yaxis_title="delta", height=420)  # tall enough for all ten fields' legend
    return fig


@dataclass
class _Figures:
    """The page's plots as HTML, which sections had their data, and what the bag lacked."""

    segments: list[dict[str, Any]]
    figures: list[tuple[str, str]]
    sections: dict[str, bool]
    notes: list[str]


def _figures(msgs: dict[str, list[tuple[int, Any]]]) -> _Figures:
    """The timeline, trajectory and deltas plots, each when the bag has its topics (else a note)."""
    segs = _segments(msgs.get(tn.SEQUENCER_PROGRESS, []))
    res = _Figures(segs, [], {}, [])
    res.sections["timeline"] = bool(segs)
    if segs:
        res.figures.append(("timeline", _figure_html(_timeline_figure(segs))))
    else:
        res.notes.append(f"no {tn.SEQUENCER_PROGRESS} in this bag: no skill timeline")

    res.sections["trajectory"] = bool(msgs.get(tn.EE_POSE))
    if msgs.get(tn.EE_POSE):
        fig = _trajectory_figure(msgs[tn.EE_POSE], msgs.get(tn.POSE_TARGET) or [])
        res.figures.append(("trajectory", _figure_html(fig)))
    else:
        res.notes.append(f"no {tn.EE_POSE} in this bag: no trajectory")

    t, d, fields = _deltas(msgs.get(tn.PARAM_DELTA, []))
    res.sections["deltas"] = len(t) > 0
    if len(t):
        res.figures.append(("deltas", _figure_html(_deltas_figure(t, d, fields))))
    else:
        res.notes.append(f"no {tn.PARAM_DELTA} in this bag (no refiner ran): no deltas")
    return res


def _video_html(video: VideoResult, topic: str) -> list[str]:
    return ["<h2>Video</h2>",
            f'<video id="run-video" controls muted playsinline width="{video.width * 2}" '
            f'src="data:video/mp4;base64,{base64.b64encode(video.path.read_bytes()).decode()}"></video>',
            f"<p>{video.frames} frames of {html.escape(topic)} at {video.fps:g} fps (overlay: {video.overlay}); "
            f"also <a href='video.mp4'>video.mp4</a></p>"]


def _faults_html(faults: dict[str, Any] | None) -> list[str]:
    parts = ["<h2>Rejects and drops</h2>"]
    if faults is not None:
        per_node = dict(sorted(faults.get("per_node", {}).items()))
        counters = sorted({k for c in per_node.values() for k in c})
        rows = [[k] + [c.get(k, "") for c in per_node.values()] for k in counters]  # a counter per row
        parts.append(_table(rows, ["counter", *per_node]))
        parts.append("<p>untrusted: " + html.escape("; ".join(faults.get("untrusted", [])) or "none") + "</p>")
    else:
        parts.append("<p>no faults.json beside the bag (not a run folder of skillgraph run)</p>")
    return parts


def _bag_html(bag: Path) -> list[str]:
    meta_rows, meta = _metadata(bag)
    return ["<h2>Bag</h2>", f"<p>{html.escape(str(bag))}</p>", _table(meta_rows, ["topic", "type", "messages"]),
            "<pre>" + html.escape(json.dumps(meta, indent=1)) + "</pre>"]


def _page(title: str, plotly_js: str, parts: Sequence[str]) -> str:
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>skillgraph run report: {html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:1100px}} table{{border-collapse:collapse;margin:.5em 0}}
td,th{{border:1px solid #ccc;padding:2px 8px;text-align:left}} .figure{{margin:1em 0}}</style>
<script>{plotly_js}</script></head>
<body><h1>Run report: {html.escape(title)}</h1>
{''.join(parts)}
</body></html>
"""


def write_report(bag: str | Path, out: str | Path, topic: str = tn.STATIC_IMAGE, fps: float = 10.0) -> ReportResult:
    """Write ``out/index.html`` (and ``out/video.mp4``, the embedded video as a file too)."""
    bag, out = Path(bag), Path(out)
    plotly_js = plotly_bundle()  # before any output: a damaged install writes nothing
    msgs = read_bag(bag, list(dict.fromkeys([topic, *VIDEO_TOPICS, *PAGE_TOPICS])))  # one read for video and page
    video = write_video(bag, out / "video.mp4", topic, fps, messages=msgs)  # refuses before it makes out/
    figs = _figures(msgs)
    faults_file = bag.parent / "faults.json"
    faults = json.loads(faults_file.read_text()) if faults_file.is_file() else None
    figs.sections["faults"] = faults is not None

    parts = _video_html(video, topic)
    if figs.segments:
        rows = [[s["skill"], f"{s['start']:.2f}", "-" if s["entry"] is None else f"{s['entry']:.2f}",
                 f"{s['end']:.2f}", s["result"] or "-"] for s in figs.segments]
        parts += ["<h2>Skills</h2>", _table(rows, ["skill", "start (s)", "entry move until (s)", "end (s)", "result"])]
    parts += [f'<div class="figure">{fig_html}</div>' for _, fig_html in figs.figures]
    parts += _faults_html(faults)
    parts += _bag_html(bag)
    if figs.notes:
        parts.append("<h2>Not in this bag</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in figs.notes)
                     + "</ul>")
    path = out / "index.html"
    path.write_text(_page(bag.parent.name, plotly_js, parts))
    return ReportResult(path, figs.sections, video.frames)
