"""``skillgraph-bag video``: an H.264 MP4 (PyAV) or GIF of a bag's image topic with the task's
progress written on every frame; bad bags refused with one line."""

from __future__ import annotations

import numpy as np
import pytest

from msgs_py import convert, qos
from msgs_py import topics as T
from msgs_py.skill_msgs import Progress, progress_to_cdr
from skillgraph.bags.rosbag import BagWriter
from skillgraph.views.video import write_video
from skillgraph_cli.bag import main as bag_main

av = pytest.importorskip("av")

W, H, N = 161, 120, 12  # an odd width: H.264 4:2:0 needs even sizes, the writer pads


def _frame(i: int) -> np.ndarray:
    img = np.full((H, W, 3), 40, np.uint8)
    img[H // 2:, (2 * i) % W] = (255, 0, 0)  # a red column that moves, below the banner
    return img


def _bag(tmp_path, encoding: str = "rgb8", progress: bool = True):
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        w.add_topic(T.STATIC_IMAGE, T.TOPIC_TYPES[T.STATIC_IMAGE], qos.offered_qos(T.STATIC_IMAGE))
        if progress:
            w.add_topic(T.SEQUENCER_PROGRESS, T.TOPIC_TYPES[T.SEQUENCER_PROGRESS],
                        qos.offered_qos(T.SEQUENCER_PROGRESS))
        for i in range(N):
            stamp = 1_000_000 * (i + 1)
            if progress and i in (0, 6):  # skill A from step 0, skill B from frame 6 on (A succeeded)
                p = Progress(stamp, "A" if i == 0 else "B", 0 if i == 0 else 1, 0, "running",
                             "" if i == 0 else "A:success")
                w.write(T.SEQUENCER_PROGRESS, stamp, progress_to_cdr(p, "AB"))
            msg = convert.image_to_msg(_frame(i), stamp, "static_camera")
            msg.encoding = encoding
            w.write(T.STATIC_IMAGE, stamp, convert.to_cdr(msg))
    return bag


def test_video_has_every_frame_padded_to_even_sizes_with_the_progress_written_on_it(tmp_path):
    bag = _bag(tmp_path)
    res = write_video(bag, fps=5)
    assert res.path == tmp_path / "video.mp4" and res.frames == N and res.overlay == "sequencer progress"
    with av.open(str(res.path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and (stream.width, stream.height) == (W + 1, H)
        frames = [f.to_ndarray(format="rgb24").astype(int)[:, :W] for f in c.decode(video=0)]
    assert len(frames) == N
    strip = slice(0, 12)
    assert np.abs(frames[0][strip] - _frame(0)[strip]).max() > 60  # text and the darkened strip on the frame
    assert np.abs(frames[6][strip] - frames[5][strip]).sum() > 0  # the text changed with the skill
    assert 5 * np.abs(frames[7][strip] - frames[6][strip]).sum() < np.abs(frames[6][strip] - frames[5][strip]).sum()
    red = frames[3][H - 2, :, 0]
    assert abs(int(np.argmax(red)) - 6) <= 1  # the picture below the banner is the recorded one


def test_gif_and_a_bag_without_progress(tmp_path, capsys):
    bag = _bag(tmp_path, progress=False)
    assert bag_main(["video", str(bag), "--gif", "--out", str(tmp_path / "run.gif"), "--fps", "4"]) == 0
    assert "12 frames" in capsys.readouterr().out
    from PIL import Image

    gif = Image.open(tmp_path / "run.gif")
    assert gif.n_frames == N and gif.size == (W, H)
    assert write_video(bag, tmp_path / "x.mp4").overlay == "none"


def test_bad_bags_are_refused_with_one_line(tmp_path, capsys):
    bag = _bag(tmp_path)
    assert bag_main(["video", str(bag), "--topic", "/gripper_camera/image_raw"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no messages on /gripper_camera/image_raw; its image topics: /static_camera/image_raw" in err
    assert len(err.splitlines()) == 1
    odd = _bag(tmp_path / "enc", encoding="32FC1")
    assert bag_main(["video", str(odd)]) == 2
    err = capsys.readouterr().err.strip()
    assert "image encoding '32FC1' is not one of" in err and len(err.splitlines()) == 1
    (bag / "metadata.yaml").unlink()  # what a killed recorder leaves
    assert bag_main(["video", str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"skillgraph-reindex {bag}" in err and len(err.splitlines()) == 1
    assert bag_main(["video", str(_bag(tmp_path / "fps")), "--fps", "0"]) == 2


def test_the_overlay_counts_skills_not_characters_of_a_task_with_reverse_skills(tmp_path):
    from skillgraph.bags.rosbag import read_bag
    from skillgraph.views.video import read_overlay

    bag, task = tmp_path / "bag", "ABCDA'B'C'"  # 7 skills in 10 characters
    with BagWriter(bag) as w:
        w.add_topic(T.SEQUENCER_PROGRESS, T.TOPIC_TYPES[T.SEQUENCER_PROGRESS], qos.offered_qos(T.SEQUENCER_PROGRESS))
        for i, skill in enumerate(("A", "B'")):
            stamp = 1_000_000 * (i + 1)
            w.write(T.SEQUENCER_PROGRESS, stamp, progress_to_cdr(Progress(stamp, skill, 5 * i, 0, "running", ""), task))
    overlay = read_overlay(read_bag(bag, [T.SEQUENCER_PROGRESS]))
    assert "skill A (1/7)" in overlay.at(1_000_000), overlay.lines
    assert "skill B' (6/7)" in overlay.at(2_000_000), overlay.lines
