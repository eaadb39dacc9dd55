"""Shared pytest fixtures. bag_*: small RealSense rigs, frames and hand-built bags for the bag I/O tests;
rs_paced_pipeline: librealsense playback of a bag we wrote."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from datasets.camera import Camera, Rig
from datasets.frame import Frame
from datasets.sim.rig import rotation_rpy


@pytest.fixture
def bag_rig() -> Rig:
    """A small D455-like rig (64×48) whose colour extrinsics have a real rotation, so conventions are tested."""
    ir1 = Camera(64, 48, 38.7, 38.9, 32.3, 23.7)
    color = Camera(64, 48, 40.1, 40.2, 31.5, 24.5, "plumb_bob", (0.1, -0.05, 0.001, 0.002, 0.01))
    T_ir1_color = np.eye(4)
    T_ir1_color[:3, :3] = rotation_rpy(0.01, -0.02, 0.03)
    T_ir1_color[:3, 3] = (0.059, 0.001, -0.002)
    T_ir1_ir2 = np.eye(4)
    T_ir1_ir2[:3, 3] = (0.095, 0.0, 0.0)
    return Rig(ir1=ir1, color=color, ir2=ir1, T_ir1_color=T_ir1_color, T_ir1_ir2=T_ir1_ir2)


@pytest.fixture
def bag_make_frames() -> Callable[..., list[Frame]]:
    """make(rig, n, seed=0, t0=10.0, fps=30.0, emitter=alternating): random frames, every image distinct."""
    def make(rig: Rig, n: int, seed: int = 0, t0: float = 10.0, fps: float = 30.0,
             emitter: Callable[[int], bool | None] = lambda i: i % 2 == 0) -> list[Frame]:
        rng = np.random.default_rng(seed)
        h, w = rig.ir1.height, rig.ir1.width
        frames = []
        for i in range(n):
            frames.append(Frame(
                t=t0 + i / fps,
                ir=rng.integers(0, 256, (h, w), dtype=np.uint8),
                depth=rng.integers(0, 6000, (h, w), dtype=np.uint16),
                color=rng.integers(0, 256, (rig.color.height, rig.color.width, 3), dtype=np.uint8),
                emitter_on=emitter(i),
                index=i,
                ir2=rng.integers(0, 256, (h, w), dtype=np.uint8),
            ))
        return frames
    return make


@pytest.fixture
def bag_write_raw() -> Callable[..., Path]:
    """write(path, messages, fmt="ros1", storage="mcap"): a bag from (topic, msgtype, bag_time_ns, bytes-or-message)
    tuples, for recordings our BagWriter would never produce (foreign layouts, odd encodings, broken streams)."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2

    from datasets.realsense_msgs import typestore_for

    def write(path: Path, messages, fmt: str = "ros1", storage: str = "mcap") -> Path:
        store = typestore_for(fmt)
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        writer = Writer1(path) if fmt == "ros1" else Writer2(path, version=9, storage_plugin=plugin)
        serialize = store.serialize_ros1 if fmt == "ros1" else store.serialize_cdr
        conns = {}
        with writer:
            for topic, msgtype, t, payload in messages:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                raw = payload if isinstance(payload, (bytes, bytearray)) else bytes(serialize(payload, msgtype))
                writer.write(conns[topic], int(t), bytes(raw))
        return path
    return write


class BagMessages:
    """Message builders for hand-made bags (rosbags message objects, so any step/encoding/endianness goes)."""

    def __init__(self, fmt: str):
        from datasets.realsense_msgs import typestore_for

        self.fmt = fmt
        self.types = typestore_for(fmt).types

    def header(self, stamp_ns: int, frame_id: str = ""):
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        time = self.types["builtin_interfaces/msg/Time"](sec, nsec)
        Header = self.types["std_msgs/msg/Header"]
        return Header(0, time, frame_id) if self.fmt == "ros1" else Header(time, frame_id)

    def image(self, pixels: np.ndarray, stamp_ns: int, encoding: str, frame_id: str = "", pad: int = 0,
              bigendian: bool = False):
        """An Image holding `pixels` as given (bytes per pixel from the array), rows padded by `pad` bytes."""
        a = np.ascontiguousarray(pixels)
        if a.dtype.itemsize == 2:
            a = a.astype(">u2" if bigendian else "<u2")
        h, w = a.shape[:2]
        rows = a.reshape(h, -1).view(np.uint8)
        padded = np.zeros((h, rows.shape[1] + pad), np.uint8)
        padded[:, :rows.shape[1]] = rows
        return self.types["sensor_msgs/msg/Image"](self.header(stamp_ns, frame_id), h, w, encoding, int(bigendian),
                                                   padded.shape[1], padded.reshape(-1))

    def camera_info(self, camera: Camera, stamp_ns: int = 0, frame_id: str = ""):
        K = np.array([camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1], float)
        P = np.array([camera.fx, 0, camera.cx, 0, 0, camera.fy, camera.cy, 0, 0, 0, 1, 0], float)
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
        return self.types["sensor_msgs/msg/CameraInfo"](self.header(stamp_ns, frame_id), camera.height, camera.width,
                                                        "plumb_bob", np.zeros(5), K, np.eye(3).reshape(9), P, 0, 0,
                                                        roi)


@pytest.fixture
def bag_msgs() -> Callable[[str], BagMessages]:
    """bag_msgs(fmt) -> BagMessages for "ros1" or "ros2"."""
    return BagMessages


@pytest.fixture
def rs_paced_pipeline() -> Callable[[Path], object]:
    """rs_paced_pipeline(path) -> a started pyrealsense2 pipeline playing the bag at the reader's pace (skips
    without pyrealsense2). Real time goes off on the resolved device before streaming starts, and pipeline.start
    reuses that device: turned off after start, a loaded machine let the player, at the recorded rate meanwhile,
    overwrite the first frame in the pipeline's one-frame queue (seen in CI)."""
    rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)

    def start(path: Path):
        config = rs.config()
        config.enable_device_from_file(str(path), repeat_playback=False)
        pipeline = rs.pipeline()
        config.resolve(rs.pipeline_wrapper(pipeline)).get_device().as_playback().set_real_time(False)
        pipeline.start(config)
        assert not pipeline.get_active_profile().get_device().as_playback().is_real_time()
        return pipeline
    return start


PLAYBACK_TRIES = 3


@pytest.fixture
def rs_complete_playback() -> Callable[..., object]:
    """rs_complete_playback(play, expected) -> play()'s result, played again while fewer than `expected` frames
    arrived (at most PLAYBACK_TRIES times; `play` returns the list of frames it read, or a tuple that starts with it).
    Even at the reader's pace a slow machine can let librealsense's player overwrite a frame in the pipeline's
    one-frame queue (seen in CI: the first of six, or all three, missing); a bag that lacks a frame fails every try."""
    def complete(play: Callable[[], list], expected: int):
        for _ in range(PLAYBACK_TRIES):
            result = play()
            frames = result[0] if isinstance(result, tuple) else result
            if len(frames) >= expected:
                break
        return result
    return complete
