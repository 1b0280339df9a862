"""How fast ``skillgraph-bag video`` writes a 4-skill task's video, on one core.

    python bench/video.py            # ~1 minute, writes bench/video.json

Records task ABCD on the node graph with the static camera on every second control step
(``skillgraph run --task ABCD --record --camera-every 2``, the shipped agent), then, pinned
to one CPU (``sched_setaffinity``), writes its MP4 (H.264 through PyAV, the overlay drawn on
every frame) and, as the peer in the same run, the plain GIF of the same frames with
``skillgraph-bag gif`` (Pillow, no overlay), ``--rounds`` times each, interleaved. Reported:
seconds per 100 frames (reading the bag included), medians, and their ratio.

Then the run's report page (``skillgraph-bag report``) is loaded ``--rounds`` times in headless
Chromium (Playwright, every core): seconds to the load event and to all its plots drawn, against a blank
page and against the same page with plotly's full bundle (what the ``plotly`` package inlines) in place
of the vendored gl3d one, interleaved in the same browser; and the console errors.

Goals (issue 17): the MP4 in <= 2 s per 100 frames on one core; the report page loaded, its plots
drawn, in <= 2 s with no console errors.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import benchlib  # bench/benchlib.py, first: it puts this checkout on sys.path

from ros_nodes.launch.launcher import run_task
from skillgraph.views.gif import write_gif
from skillgraph.views.video import write_video
from skillgraph.wire import topics as tn


def _report_load(bag: Path, d: Path, rounds: int) -> dict:
    """Seconds from navigation to the load event and to all plots drawn, of the bag's report
    page in headless Chromium (Playwright), against a blank page and the same page with the full
    plotly bundle in the same browser."""
    import shutil

    from playwright.sync_api import sync_playwright
    from plotly.offline import get_plotlyjs

    from skillgraph.views.report import plotly_bundle, write_report

    rep = write_report(bag, d / "report")
    blank = d / "blank.html"
    blank.write_text("<!DOCTYPE html><html><body><p>blank</p></body></html>")
    full = rep.path.with_name("full_bundle.html")  # the peer: the same page, plotly's full bundle
    html, ours = rep.path.read_text(), plotly_bundle()
    assert html.count(ours) == 1
    full.write_text(html.replace(ours, get_plotlyjs()))
    times: dict[str, list[float]] = {"blank": [], "load": [], "drawn": [], "full_load": [], "full_drawn": []}
    errors: list[str] = []

    def load(page, path: Path, key: str) -> None:
        t0 = time.perf_counter()
        page.goto(path.as_uri(), wait_until="load")
        times[key].append(time.perf_counter() - t0)
        if key != "blank":
            page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= 3")
            times[key.replace("load", "drawn")].append(time.perf_counter() - t0)

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium") or "/usr/bin/chromium",
                                    args=["--no-sandbox"])
        try:
            for _ in range(rounds):
                for path, key in ((blank, "blank"), (rep.path, "load"), (full, "full_load")):
                    page = browser.new_page()
                    if key == "load":
                        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                        page.on("pageerror", lambda e: errors.append(str(e)))
                    load(page, path, key)
                    page.close()
        finally:
            browser.close()
    med = {k: round(statistics.median(v), 3) for k, v in times.items()}
    return {"page_bytes": rep.path.stat().st_size, "full_bundle_page_bytes": full.stat().st_size,
            "plotly_bundle": "plotly.js gl3d partial bundle (vendored, skillgraph/views/assets)",
            **{f"{k}_s": [round(x, 3) for x in v] for k, v in times.items()},
            **{f"{k}_s_median": v for k, v in med.items()},
            "over_blank": round(med["load"] / med["blank"], 1),
            "drawn_over_full_bundle_drawn": round(med["drawn"] / med["full_drawn"], 3),
            "console_errors": errors}


def main() -> int:
    ap = benchlib.parser(__doc__, __file__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--camera-every", type=int, default=2, help="control steps between static camera frames")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        res = run_task("ABCD", seed=0, record=True, policy="sac-n-gmm", out=Path(d), static_every=args.camera_every,
                       log=lambda *a: None)
        if not res.ok or res.bag is None:
            raise SystemExit(f"the recording run failed: {res.died} {res.result}")
        completed = sum(bool(s["success"]) for s in res.result["skills"])
        cores = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {sorted(cores)[0]})  # one core for the video
        load_watch = benchlib.start()
        rounds = []
        for r in range(args.rounds):
            t0 = time.perf_counter()
            v = write_video(res.bag, Path(d) / f"v{r}.mp4", tn.STATIC_IMAGE, fps=15)
            t_mp4 = time.perf_counter() - t0
            t0 = time.perf_counter()
            n_gif = write_gif(res.bag, tn.STATIC_IMAGE, Path(d) / f"g{r}.gif", fps=15, max_frames=10_000)
            t_gif = time.perf_counter() - t0
            assert n_gif == v.frames
            rounds.append({"frames": v.frames, "mp4_s": round(t_mp4, 3), "gif_s": round(t_gif, 3),
                           "mp4_bytes": v.path.stat().st_size, "size": f"{v.width}x{v.height}"})
            print(f"round {r}: {rounds[-1]}", flush=True)
        os.sched_setaffinity(0, cores)  # the browser gets the machine, as a user's would
        page = _report_load(res.bag, Path(d), args.rounds)
    frames = rounds[0]["frames"]
    mp4 = statistics.median(r["mp4_s"] for r in rounds)
    gif = statistics.median(r["gif_s"] for r in rounds)
    per100 = round(100 * mp4 / frames, 3)
    result = benchlib.header(__file__) | {
        "params": {"task": "ABCD", "seed": 0, "policy": "sac-n-gmm (shipped agent)",
                   "skills_completed": completed,
                   "camera_every_control_steps": args.camera_every, "rounds": args.rounds, "cpus": 1,
                   "codec": "libx264 crf 23 preset veryfast, yuv420p"},
        "frames": frames, "mp4_s_median": mp4, "gif_s_median": gif,
        "mp4_s_per_100_frames": per100, "gif_s_per_100_frames": round(100 * gif / frames, 3),
        "mp4_over_gif_time": round(mp4 / gif, 3),
        "report_page": page,
        "goals_met": {"mp4 <= 2 s per 100 frames on one core": per100 <= 2.0,
                      "report page loads (plots drawn) in <= 2 s with no console errors":
                          page["drawn_s_median"] <= 2.0 and not page["console_errors"]},
        "rounds": rounds}
    benchlib.save(result, args.out, load_watch)
    print(json.dumps({k: result[k] for k in ("frames", "mp4_s_per_100_frames", "gif_s_per_100_frames",
                                             "mp4_over_gif_time", "report_page", "goals_met")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
