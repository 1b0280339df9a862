"""The run report (``skillgraph-bag report``, ``skillgraph run --record --report``) in a real
headless browser: Debian's Chromium driven by Playwright. The page loads from disk with no
network, its video plays, its plots render, the console stays clean; the screenshot is kept
in the test's output folder."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ros_helpers import reserve_domain_id
from ros_nodes.launch import launcher
from skillgraph_cli.bag import main as bag_main

pytestmark = pytest.mark.slow  # a graph run and a browser

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report_runs")
    with reserve_domain_id() as domain:
        rc = launcher.main(["run", "--task", "AB", "--seed", "1", "--record", "--report", "--camera-every", "4",
                            "--domain-id", str(domain), "--out", str(out), "--timeout", "240"])
    assert rc == 0
    (folder,) = out.iterdir()
    return folder


def test_the_report_loads_offline_plays_its_video_and_renders_its_plots(run_folder, tmp_path):
    from playwright.sync_api import sync_playwright

    page_file = run_folder / "report" / "index.html"
    assert page_file.is_file(), "skillgraph run --record --report writes the report next to the bag"
    assert Path(CHROMIUM).is_file(), f"no Chromium at {CHROMIUM}: apt-get install chromium (make browser does)"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.route("**/*", lambda route: route.continue_() if route.request.url.startswith(("file:", "data:"))
                       else (errors.append(f"network request: {route.request.url}"), route.abort()))
            page.goto(page_file.as_uri(), wait_until="load")
            page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= 3",
                                   timeout=20_000)
            assert page.evaluate("document.querySelectorAll('.js-plotly-plot').length") == 3  # timeline, 3D, deltas
            # plotly.js draws nothing, silently, for a trace type its bundle lacks: every trace must
            # come out of plotting with the type it was given and visible.
            drawn = page.evaluate("Array.from(document.querySelectorAll('.js-plotly-plot')).map(g => "
                                  "g.data.map((t, i) => [t.type || 'scatter', g._fullData[i].type, "
                                  "g._fullData[i].visible]))")
            assert [len(traces) > 0 for traces in drawn] == [True] * 3
            assert all(given == used and visible is True for traces in drawn for given, used, visible in traces), drawn
            assert {used for traces in drawn for _, used, _ in traces} == {"scatter", "scatter3d"}
            assert len(drawn[0]) == 2  # one segment per skill of task AB
            assert "A" in page.inner_text("table") and "success" in page.inner_text("table")
            # B starts where A left the hand, at the drawer handle: the table says until when it entered.
            rows = page.evaluate("Array.from(document.querySelectorAll('table')[0].rows)"
                                 ".map(r => Array.from(r.cells).map(c => c.innerText))")
            assert rows[0] == ["skill", "start (s)", "entry move until (s)", "end (s)", "result"], rows
            (_, _, a_entry, _, _), (_, b_start, b_entry, b_end, _) = rows[1:3]
            assert a_entry == "-" and float(b_start) < float(b_entry) < float(b_end), rows
            page.evaluate("document.getElementById('run-video').play()")
            page.wait_for_function("document.getElementById('run-video').currentTime > 0.3", timeout=20_000)
            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=True)
            print(f"screenshot: {shot}")
            assert shot.stat().st_size > 20_000
            assert errors == []
        finally:
            browser.close()


def test_a_report_of_a_bag_without_the_camera_is_refused_with_one_line(run_folder, tmp_path, capsys):
    assert bag_main(["report", str(run_folder / "bag"), "--topic", "/no/camera", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no messages on /no/camera" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()  # nothing written
    assert launcher.main(["run", "--task", "A", "--report"]) == 2  # --report without --record


def test_eval_records_example_trials_on_the_graph_with_a_video_per_outcome(tmp_path, capsys):
    import json

    from skillgraph_cli import evaluate

    assert evaluate.main(["--policy", "n-gmm", "--tasks", "A", "--skill-trials", "1", "--task-trials", "1",
                          "--seeds", "0", "--workers", "1", "--record-examples", "1", "--out", str(tmp_path)]) == 0
    ex = json.loads((tmp_path / "examples" / "examples.json").read_text())
    (trial,) = ex["tasks"]["A"]["trials"]
    assert trial["seed"] == evaluate.EXAMPLE_SEED_BASE and Path(trial["bag"], "metadata.yaml").is_file()
    kind = "success" if trial["success"] else "failure"
    video = Path(ex["tasks"]["A"]["videos"][kind])
    assert video == tmp_path / "examples" / f"A_{kind}.mp4" and video.stat().st_size > 1000
    assert f"examples of A: {int(trial['success'])}/1 completed on the graph" in capsys.readouterr().out
    assert evaluate.main(["--policy", "n-sac-gmm", "--agents", str(tmp_path), "--tasks", "A", "--record-examples",
                          "1", "--out", str(tmp_path / "x")]) == 2
    assert "n-sac-gmm's per-skill agents" in capsys.readouterr().err  # refused before any trial ran


def test_the_report_inlines_the_vendored_plotly_bundle_and_refuses_a_damaged_one(tmp_path):
    from plotly.offline import get_plotlyjs_version

    from skillgraph.errors import AssetError
    from skillgraph.views import report

    # The pinned plotly package writes figures for the bundle's plotly.js (update both together).
    assert get_plotlyjs_version() == report.PLOTLY_BUNDLE_VERSION
    js = report.plotly_bundle()
    assert f"plotly.js (gl3d - minified) v{report.PLOTLY_BUNDLE_VERSION}" in js[:200]
    damaged = tmp_path / "plotly-gl3d.min.js"
    damaged.write_bytes(report.PLOTLY_BUNDLE.read_bytes()[:-10] + b"/*edited*/")
    with pytest.raises(AssetError, match=f"{damaged}: SHA-256 .* damaged or was replaced"):
        report.plotly_bundle(damaged)
    with pytest.raises(AssetError, match="cannot be read"):
        report.plotly_bundle(tmp_path / "missing.js")


def test_a_report_with_a_damaged_bundle_writes_nothing_and_says_which_file(run_folder, tmp_path, monkeypatch, capsys):
    from skillgraph.views import report

    damaged = tmp_path / "plotly-gl3d.min.js"
    damaged.write_text("not plotly")
    monkeypatch.setattr(report, "PLOTLY_BUNDLE", damaged)
    out = tmp_path / "report"
    assert bag_main(["report", str(run_folder / "bag"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(damaged) in err and len(err.splitlines()) == 1
    assert not out.exists()
