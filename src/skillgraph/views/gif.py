"""A looping GIF from a bag's ``sensor_msgs/Image`` topic: see what the robot did, without ROS.

The frames are the recorded images in log-time order (``rgb8``, ``bgr8`` or ``mono8``);
``--every`` keeps one frame in N and ``--max-frames`` caps the length, so a README GIF of a
whole episode stays small. Pillow writes it (it comes with matplotlib).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from skillgraph.bags.rosbag import read_bag
from skillgraph.errors import BagError

__all__ = ["image_array", "write_gif"]

_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}


def image_array(msg: Any, where: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a rosbags ``sensor_msgs/msg/Image``; BagError naming ``where`` otherwise."""
    channels = _CHANNELS.get(msg.encoding)
    if channels is None:
        raise BagError(f"{where}: image encoding {msg.encoding!r} is not one of {sorted(_CHANNELS)}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if h < 1 or w < 1 or step < w * channels or data.size < h * step:
        raise BagError(f"{where}: image of {h}x{w} ({msg.encoding}, step {step}) holds {data.size} bytes")
    img = data[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    if channels == 1:
        img = np.repeat(img, 3, axis=2)
    elif msg.encoding == "bgr8":
        img = img[..., ::-1]
    return np.ascontiguousarray(img)


def write_gif(bag: str | Path, topic: str, out: str | Path, fps: float = 10.0, every: int = 1,
              max_frames: int = 300) -> int:
    """Write ``out`` (a looping GIF) from ``topic`` of ``bag``; returns the number of frames."""
    if fps <= 0 or every < 1 or max_frames < 1:
        raise ValueError(f"fps must be > 0 and every, max_frames >= 1, got {fps}, {every}, {max_frames}")
    msgs = read_bag(bag, [topic]).get(topic)
    if not msgs:
        raise BagError(f"bag {bag} has no messages on {topic}")
    from PIL import Image

    frames = [Image.fromarray(image_array(m, f"bag {bag}, {topic} message {i}"))
              for i, (_, m) in enumerate(msgs[::every][:max_frames])]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0,
                   optimize=True)
    return len(frames)
