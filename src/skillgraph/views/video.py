"""A video of a run from its bag: any ``sensor_msgs/Image`` topic as H.264 MP4 (PyAV) or a GIF,
with what the graph was doing written over each frame.

    skillgraph-bag video recordings/runs/RUN/bag                 # -> recordings/runs/RUN/video.mp4
    skillgraph-bag video BAG --topic /gripper_camera/image_raw --fps 15 --out gripper.mp4
    skillgraph-bag video BAG --gif --out run.gif                 # small and looping, for a README

The overlay comes from the bag itself, matched to each image by its header stamp (simulated
time): on a tabletop run the task, the active skill, its position in the task and its
control step from ``/sequencer/progress`` (and the last outcome, e.g. ``B: success``); on a
SAC-Q run (stacking, gear assembly) the episode, step and scheduled intention from
``/sacq/intention``. Frames are encoded in log-time order; odd sizes are padded by one pixel
(H.264's 4:2:0 needs even ones).

Refused with one line: a bag without the topic (the image topics it has are named), an
image encoding other than rgb8/bgr8/mono8, a bag from a killed recorder (no metadata.yaml:
run ``skillgraph-reindex`` on it first).
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.bags.rosbag import read_bag
from skillgraph.errors import BagError, UnknownSkillError
from skillgraph.skill_ids import parse_task
from skillgraph.views.gif import image_array
from skillgraph.wire import topics as tn
from skillgraph.wire.progress import progress_values
from skillgraph.wire.stamp_join import time_ns

__all__ = ["Overlay", "VideoResult", "progress_records", "read_overlay", "write_video"]

IMAGE_TYPE = "sensor_msgs/msg/Image"


@dataclass
class Overlay:
    """Lines to write over the frame at each stamp (the latest entry at or before it)."""

    stamps: list[int] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)

    def at(self, stamp_ns: int) -> str:
        i = bisect.bisect_right(self.stamps, stamp_ns) - 1
        return self.lines[i] if i >= 0 else ""


def progress_records(msgs: Iterable[tuple[int, Any]]) -> Iterator[tuple[int, dict[str, str]]]:
    """(stamp_ns, values) of each ``/sequencer/progress`` message of a bag (``read_bag`` rows; typed or
    an older bag's DiagnosticArray); one not of the sequencer's shape (a foreign publisher's) is skipped."""
    for _, m in msgs:
        if (values := progress_values(m)) is not None:
            yield time_ns(m.header.stamp), values


@lru_cache(maxsize=16)
def _task_length(task: str) -> str:
    """How many skills ``task`` runs: ``ABCDA'B'C'`` is 7 (len() would count the primes too)."""
    try:
        return str(len(parse_task(task)))
    except UnknownSkillError:  # a foreign publisher's task string: nothing to count
        return "?"


def _progress_overlay(msgs: Iterable[tuple[int, Any]]) -> Overlay:
    out, last_end = Overlay(), ""
    for stamp, v in progress_records(msgs):
        task, active, state = v.get("task", ""), v.get("active", ""), v.get("state", "")
        if v.get("ended"):
            skill, _, result = v["ended"].partition(":")
            last_end = f"   {skill}: {result}"
        try:
            where = f"skill {active} ({int(v.get('index', -1)) + 1}/{_task_length(task)})  step {int(v.get('step', 0))}"
        except ValueError:
            continue
        if active and v.get("entering") == "1":
            where += "  entry move"
        text = f"task {task}   " + (where if active else state) + last_end
        out.stamps.append(stamp)
        out.lines.append(text)
    return out


def _sacq_overlay(msgs: Iterable[tuple[int, Any]]) -> Overlay:
    from skillgraph.wire.sacq import RecordError, parse_record

    out = Overlay()
    for log_ns, m in msgs:
        try:
            v, _ = parse_record(m, "intention", intentions=None)
        except RecordError:
            continue
        out.stamps.append(v["stamp_ns"] if v["stamp_ns"] is not None else log_ns)
        out.lines.append(f"episode {v['episode']}  step {v['step']}   intention {v['name']}")
    return out


def read_overlay(msgs: Mapping[str, list[tuple[int, Any]]]) -> Overlay:
    """The overlay of a bag's messages (``read_bag`` output): sequencer progress, else SAC-Q intentions."""
    if msgs.get(tn.SEQUENCER_PROGRESS):
        return _progress_overlay(msgs[tn.SEQUENCER_PROGRESS])
    if msgs.get(tn.SACQ_INTENTION):
        return _sacq_overlay(msgs[tn.SACQ_INTENTION])
    return Overlay()


def _image_topics(bag: Path) -> list[str]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return sorted(c.topic for c in reader.connections if c.msgtype == IMAGE_TYPE)


class _Banner:
    """Writes one line of text on a dark strip at the top of a frame (Pillow)."""

    def __init__(self, height: int) -> None:
        from PIL import ImageFont

        self.size = max(10, round(height / 24))
        self.font = ImageFont.load_default(size=self.size)
        self.strip = self.size + 8

    def draw(self, img: np.ndarray, text: str) -> np.ndarray:
        if not text:
            return img
        from PIL import Image, ImageDraw

        out = img.copy()
        out[: self.strip] = (out[: self.strip].astype(np.uint16) * 2 // 5).astype(np.uint8)  # darken
        pil = Image.fromarray(out)
        ImageDraw.Draw(pil).text((6, 3), text, fill=(255, 255, 255), font=self.font)
        return np.asarray(pil)


@dataclass
class VideoResult:
    path: Path
    frames: int
    width: int
    height: int
    fps: float
    encode_s: float  # decoding the images, drawing and encoding, without reading the bag
    overlay: str  # where the overlay came from


VIDEO_TOPICS = (tn.SEQUENCER_PROGRESS, tn.SACQ_INTENTION)  # what the overlay reads, beside the images


def write_video(bag: str | Path, out: str | Path | None = None, topic: str = tn.STATIC_IMAGE, fps: float = 10.0,
                gif: bool = False, gif_width: int = 320,
                messages: Mapping[str, list[tuple[int, Any]]] | None = None) -> VideoResult:
    """Write ``topic`` of ``bag`` as an MP4 (H.264, yuv420p) or, ``gif``, a looping GIF at most
    ``gif_width`` pixels wide; default ``out``: ``video.mp4`` / ``video.gif`` beside the bag.
    ``messages``: the bag's ``topic`` and :data:`VIDEO_TOPICS` already read (``read_bag``), so a
    caller that needs more of the bag reads it once."""
    bag = Path(bag)
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    out = Path(out) if out is not None else bag.parent / ("video.gif" if gif else "video.mp4")
    # read_bag names a killed recorder's bag and points at skillgraph-reindex
    msgs = read_bag(bag, [topic, *VIDEO_TOPICS]) if messages is None else messages
    images = msgs.get(topic)
    if not images:
        have = _image_topics(bag)
        raise BagError(f"bag {bag} has no messages on {topic}; its image topics: {', '.join(have) or 'none'}")
    if not hasattr(images[0][1], "encoding"):
        raise BagError(f"bag {bag}: {topic} is not a sensor_msgs/Image topic")
    overlay = read_overlay(msgs)
    source = ("sequencer progress" if msgs.get(tn.SEQUENCER_PROGRESS) else
              "SAC-Q intentions" if msgs.get(tn.SACQ_INTENTION) else "none")
    t0 = time.perf_counter()
    first = image_array(images[0][1], f"bag {bag}, {topic} message 0")
    h, w = first.shape[:2]
    banner = _Banner(h)

    def frames() -> Iterator[np.ndarray]:
        for i, (_, m) in enumerate(images):
            img = image_array(m, f"bag {bag}, {topic} message {i}")
            if img.shape[:2] != (h, w):
                raise BagError(f"bag {bag}, {topic} message {i}: {img.shape[1]}x{img.shape[0]} after "
                               f"{w}x{h} frames: one video needs one size")
            yield banner.draw(img, overlay.at(time_ns(m.header.stamp)))

    out.parent.mkdir(parents=True, exist_ok=True)
    n = _write_gif(frames(), out, fps, gif_width) if gif else _write_mp4(frames(), out, fps, w, h)
    return VideoResult(out, n, w, h, fps, round(time.perf_counter() - t0, 3), source)


def _write_mp4(frames: Iterable[np.ndarray], out: Path, fps: float, w: int, h: int) -> int:
    from fractions import Fraction

    import av

    ew, eh = w + w % 2, h + h % 2
    n = 0
    with av.open(str(out), mode="w") as container:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1000))
        stream.width, stream.height, stream.pix_fmt = ew, eh, "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast"}
        for img in frames:
            if (ew, eh) != (w, h):
                img = np.pad(img, ((0, eh - h), (0, ew - w), (0, 0)), mode="edge")
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
            n += 1
        for packet in stream.encode():
            container.mux(packet)
    return n


def _write_gif(frames: Iterable[np.ndarray], out: Path, fps: float, width: int) -> int:
    from PIL import Image

    pics = []
    for img in frames:
        pic = Image.fromarray(img)
        if pic.width > width:
            pic = pic.resize((width, round(pic.height * width / pic.width)), Image.Resampling.LANCZOS)
        pics.append(pic)
    pics[0].save(out, save_all=True, append_images=pics[1:], duration=round(1000 / fps), loop=0, optimize=True)
    return len(pics)
