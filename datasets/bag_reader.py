"""One reader for RealSense recordings: ROS1 `.bag` and ROS2 bags (sqlite3, mcap), realsense-ros or librealsense layout.

`open_recording(path)` detects the layout, reads the rig (camera_info, extrinsics) and checks the streams; then
`Recording.frames()` streams synchronised Frames (IR1 is the master stream; depth, colour and IR2 are attached when
their stamp is within `sync_tolerance`, else None) with memory bounded by a few frames whatever the bag's length.
Every user mistake surfaces as a one-line InputError; a recoverable glitch (a malformed, out-of-order or duplicated
frame) is logged as one warning line and the frame skipped. The rooms it uses: bag_files (what kind of bag),
bag_rig (cameras and extrinsics), bag_sync (IR1-master synchronisation), bag_metadata (emitter state), bag_summary
(`slam info`'s pass).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterator

import numpy as np

from datasets import realsense_msgs as rsm
from datasets.bag_files import bag_error, resolve_bag_path, ros1_index_pos
from datasets.bag_metadata import EmitterMetadata
from datasets.bag_rig import RigReader
from datasets.bag_summary import RecordingSummary, summarise
from datasets.bag_sync import Pending, Synchroniser
from datasets.calibration import Calibration
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.image_msgs import ImageMsg, header_stamp_ns, image_array, parse_image
from datasets.layouts import Layout, StreamTopics, resolve_layout
from datasets.trajectory import Trajectory, quaternion_to_rotation, read_tum

log = logging.getLogger(__name__)

DEFAULT_SYNC_TOLERANCE = 0.015  # s: under half a frame period at 30 fps, so a frame never matches two neighbours
_MAX_WARNINGS = 20
GROUND_TRUTH_FILE = "groundtruth.tum"


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording: message type and message count."""

    name: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class StreamFormat:
    """An image stream as the first message shows it."""

    topic: str
    width: int
    height: int
    encoding: str


class Recording(RigReader):
    """An open recording: `.layout`, `.rig`, `.topics`, `.ground_truth`, `.frames()`. Close it (or use `with`)."""

    def __init__(self, path: str | Path, ir_topic: str | None = None, depth_topic: str | None = None,
                 color_topic: str | None = None, sync_tolerance: float = DEFAULT_SYNC_TOLERANCE,
                 calibration: Calibration | None = None):
        from rosbags.highlevel import AnyReader

        self.path = Path(path)
        self._calibration = calibration
        # where IR1's intrinsics (and the colour camera's with its extrinsic) came from: "bag", "given" or
        # "given, replacing the bag's"
        self.ir1_calibration = self.color_calibration = "bag"
        self.sync_tolerance = float(sync_tolerance)
        if not self.sync_tolerance > 0:
            raise InputError(f"sync tolerance must be positive, got {sync_tolerance}")
        bag_path, self.fmt = resolve_bag_path(self.path)
        self._cdr = self.fmt == "ros2"
        self._warnings = 0
        try:
            self._reader = AnyReader([bag_path], default_typestore=rsm.typestore_for(self.fmt))
            self._reader.open()
        except Exception as err:  # rosbags raises many types for damaged files (ReaderError, KeyError, struct...)
            raise self._open_error(bag_path, err) from None
        try:
            self._setup(ir_topic, depth_topic, color_topic)
        except InputError as err:
            self.close()
            message = str(err)
            raise (err if message.startswith(str(self.path)) else InputError(f"{self.path}: {message}")) from None
        except BaseException:
            self.close()
            raise

    def _open_error(self, bag_path: Path, err: Exception) -> InputError:
        if self.fmt == "ros1":
            size = bag_path.stat().st_size
            index_pos = ros1_index_pos(bag_path)
            if index_pos == 0:
                return InputError(f"{self.path}: ROS1 bag is not indexed (was the recording interrupted? "
                                  f"`rosbag reindex` repairs it)")
            if index_pos is not None and index_pos >= size:
                return InputError(f"{self.path}: truncated ROS1 bag: its index starts at byte {index_pos} but the "
                                  f"file has {size} bytes")
        return bag_error(self.path, err)

    # -- setup ---------------------------------------------------------------------------------------------------
    def _setup(self, ir_topic: str | None, depth_topic: str | None, color_topic: str | None) -> None:
        self.topics: dict[str, TopicInfo] = {
            name: TopicInfo(name, info.msgtype or "?", info.msgcount) for name, info in self._reader.topics.items()
        }
        types = {name: t.msgtype for name, t in self.topics.items()}
        self.layout: Layout = resolve_layout(types, ir_topic, depth_topic, color_topic)
        for role, stream in self._streams().items():
            if self.topics[stream.image].count == 0:
                if role == "ir":
                    raise InputError(f"{self.path}: IR topic {stream.image} has no messages")
                self._drop_stream(role, f"{role} topic {stream.image} has no messages")
        firsts = self._first_messages(self._static_topics())
        self._first_images: dict[str, ImageMsg] = {}
        for role, stream in self._streams().items():
            self._first_images[role] = parse_image(firsts[stream.image][1], self._cdr, stream.image)
        self.rig = self._read_rig(firsts)
        self._check_streams()
        self._ground_truth_loaded = False
        self._ground_truth: Trajectory | None = None
        self.ground_truth_source: str | None = None

    @property
    def frame_count(self) -> int:
        """IR1 messages in the bag: the most frames `frames()` can yield."""
        return self.topics[self.layout.ir.image].count

    @property
    def streams(self) -> dict[str, StreamFormat]:
        """The image streams in use ("ir", "depth", "color", "ir2") with topic, resolution and encoding."""
        return {role: StreamFormat(s.image, self._first_images[role].width, self._first_images[role].height,
                                   self._first_images[role].encoding)
                for role, s in self._streams().items()}

    def _streams(self) -> dict[str, StreamTopics]:
        layout = self.layout
        streams = {"ir": layout.ir, "depth": layout.depth, "color": layout.color, "ir2": layout.ir2}
        return {role: s for role, s in streams.items() if s is not None}

    def _drop_stream(self, role: str, why: str) -> None:
        self._warn(f"{self.path}: {why}; frames carry no {role}")
        self.layout = replace(self.layout, **{role: None})

    def _static_topics(self) -> list[str]:
        names = [s.image for s in self._streams().values()]
        names += [t for s in self._streams().values() for t in (s.camera_info, s.extrinsics) if t]
        names += [t for t in (self.layout.depth_to_color, self.layout.depth_to_ir2, self.layout.depth_units) if t]
        return [n for n in dict.fromkeys(names) if n in self.topics]

    def _first_messages(self, names: list[str]) -> dict[str, tuple[int, bytes]]:
        """The first message of each topic, reading no further than needed."""
        wanted = {n for n in names if self.topics[n].count > 0}
        found: dict[str, tuple[int, bytes]] = {}
        if not wanted:
            return found
        conns = [c for c in self._reader.connections if c.topic in wanted]
        for conn, t, raw in self._messages(conns):
            if conn.topic not in found:
                found[conn.topic] = (t, raw)
                if len(found) == len(wanted):
                    break
        return found

    def _messages(self, conns):
        """rosbags' message stream, with damage mid-file turned into an InputError naming the bag."""
        it = self._reader.messages(connections=conns)
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except Exception as err:
                raise bag_error(self.path, err) from None
            yield item

    def _deserialize(self, raw: bytes, msgtype: str, topic: str):
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as err:
            raise InputError(f"{self.path}: {topic}: cannot decode {msgtype} ({err})") from None

    def _check_streams(self) -> None:
        """Encodings the pipeline can use, and IR1/depth geometry that matches camera_info."""
        for role, stream in self._streams().items():
            msg = self._first_images[role]
            pixels = image_array(msg, stream.image)  # unknown encodings raise here, naming topic and encoding
            if role in ("ir", "ir2", "depth") and pixels.ndim != 2:
                raise InputError(f"{self.path}: {role} topic {stream.image} has colour encoding {msg.encoding!r}; "
                                 f"expected mono8/8UC1 or mono16/16UC1")
            if role == "depth" and pixels.dtype != np.uint16:
                raise InputError(f"{self.path}: depth topic {stream.image} has encoding {msg.encoding!r}; "
                                 f"expected 16UC1/mono16")
            if role == "color" and pixels.dtype != np.uint8:
                raise InputError(f"{self.path}: colour topic {stream.image} has 16-bit encoding {msg.encoding!r}")
        for role, name, camera, source in (("ir", "IR", self.rig.ir1, self.ir1_calibration),
                                           ("color", "colour", self.rig.color, self.color_calibration)):
            msg = self._first_images.get(role)
            if msg is not None and camera is not None and (msg.width, msg.height) != (camera.width, camera.height):
                source = "camera_info" if source == "bag" else "given calibration"
                raise InputError(f"{self.path}: {name} topic {self._streams()[role].image} is {msg.width}x{msg.height} "
                                 f"but its {source} says {camera.width}x{camera.height}")
        ir = self._first_images["ir"]
        depth = self._first_images.get("depth")
        if depth is not None and (depth.width, depth.height) != (ir.width, ir.height):
            self._drop_stream("depth", f"depth is {depth.width}x{depth.height}, IR1 is {ir.width}x{ir.height} "
                                       f"(not aligned)")

    # -- ground truth --------------------------------------------------------------------------------------------
    @property
    def ground_truth(self) -> Trajectory | None:
        """T_world_cam of IR1 from /ground_truth/pose, else groundtruth.tum beside the bag, else None (cached)."""
        if not self._ground_truth_loaded:
            self._ground_truth_loaded = True
            self._ground_truth = self._load_ground_truth()
        return self._ground_truth

    def ground_truth_file(self) -> Path | None:
        """groundtruth.tum beside the bag (inside or beside a ROS2 bag folder), if there is one."""
        candidates = [self.path.parent / GROUND_TRUTH_FILE]
        if self.path.is_dir():
            candidates.insert(0, self.path / GROUND_TRUTH_FILE)
        return next((c for c in candidates if c.is_file()), None)

    def _load_ground_truth(self) -> Trajectory | None:
        topic = self.layout.ground_truth
        if topic and topic in self.topics and self.topics[topic].count > 0:
            conns = [c for c in self._reader.connections if c.topic == topic]
            stamps, poses = [], []
            for conn, _, raw in self._messages(conns):
                msg = self._deserialize(raw, conn.msgtype, topic)
                pose = getattr(msg, "pose", None)
                if pose is None or not hasattr(msg, "header"):
                    raise InputError(f"{self.path}: {topic} is {conn.msgtype}, expected geometry_msgs/PoseStamped")
                stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                p, q = pose.position, pose.orientation
                T = np.eye(4)
                T[:3, :3] = quaternion_to_rotation(np.array([q.x, q.y, q.z, q.w]))[0]
                T[:3, 3] = (p.x, p.y, p.z)
                poses.append(T)
            t = np.array(stamps)
            order = np.argsort(t, kind="stable")
            keep = np.concatenate([[True], np.diff(t[order]) > 0]) if len(t) else np.zeros(0, bool)
            if not keep.all() or (order != np.arange(len(t))).any():
                self._warn(f"{self.path}: {topic}: {int((~keep).sum())} duplicated and out-of-order poses sorted out")
            self.ground_truth_source = f"topic {topic}"
            return Trajectory(t[order][keep], np.array(poses)[order][keep])
        file = self.ground_truth_file()
        if file is not None:
            self.ground_truth_source = str(file)
            return read_tum(file)
        return None

    # -- frames --------------------------------------------------------------------------------------------------
    def frames(self, depth: bool = True, color: bool = True, ir2: bool = True) -> Iterator[Frame]:
        """Synchronised Frames in IR1 order; depth/colour/IR2 (each can be switched off) or None when unmatched.

        Images are read-only numpy views of the message bytes where the encoding allows it (mono8, mono16, rgb8).
        `t` is IR1's header stamp (s); `emitter_on` comes from per-frame metadata where the bag has it.
        """
        streams = self._streams()
        wanted = {"depth": depth, "color": color, "ir2": ir2}
        aux = {role: s.image for role, s in streams.items() if role != "ir" and wanted[role]}
        sync = Synchroniser(self, aux)
        role_of = {streams["ir"].image: "ir", **{topic: role for role, topic in aux.items()}}
        meta_topic = streams["ir"].metadata if streams["ir"].metadata in self.topics else None
        meta = EmitterMetadata(self, meta_topic)
        names = set(role_of) | ({meta_topic} if meta_topic else set())
        conns = [c for c in self._reader.connections if c.topic in names]
        for conn, bag_t, raw in self._messages(conns):
            if conn.topic == meta_topic:
                meta.add(raw, bag_t)
                continue
            role = role_of[conn.topic]
            try:
                stamp = header_stamp_ns(raw, self._cdr)
            except InputError as err:
                sync.bad(role, f"{self.path}: {conn.topic}: {err}; message skipped")
                continue
            if role == "ir":
                sync.add_ir(stamp, bag_t, raw)
            else:
                sync.add_aux(role, stamp, raw)
            for pending in sync.ready(bag_t):
                frame = self._assemble(pending, meta, sync)
                if frame is not None:
                    yield frame
        for pending in sync.ready(None):
            frame = self._assemble(pending, meta, sync)
            if frame is not None:
                yield frame

    def _assemble(self, pending: Pending, meta: EmitterMetadata, sync: Synchroniser) -> Frame | None:
        streams = self._streams()
        try:
            ir_msg = parse_image(pending.raw, self._cdr, streams["ir"].image)
            ir = _to_uint8(image_array(ir_msg, streams["ir"].image))
            if ir.shape != (self.rig.ir1.height, self.rig.ir1.width):
                raise InputError(f"{streams['ir'].image}: frame is {ir.shape[1]}x{ir.shape[0]}, camera_info says "
                                 f"{self.rig.ir1.width}x{self.rig.ir1.height}")
        except InputError as err:
            sync.bad("ir", f"{self.path}: {err}; frame skipped")
            return None
        sync.good()
        images: dict[str, np.ndarray | None] = {}
        for role, partner in pending.partners.items():
            images[role] = None
            if partner is None:
                continue
            try:
                pixels = image_array(parse_image(partner[1], self._cdr, streams[role].image), streams[role].image)
            except InputError as err:
                self._warn(f"{self.path}: {err}; {role} dropped for the frame at t={pending.stamp / 1e9:.6f}")
                continue
            if role == "depth":
                pixels = self._depth_mm(pixels)
            elif role == "ir2":
                pixels = _to_uint8(pixels)
            elif pixels.ndim == 2:
                pixels = np.repeat(pixels[:, :, None], 3, axis=2)
            images[role] = pixels
        index = sync.emitted
        sync.emitted += 1
        return Frame(t=pending.stamp / 1e9, ir=ir, depth=images.get("depth"), color=images.get("color"),
                     emitter_on=meta.emitter(pending.bag_t, pending.stamp), index=index, ir2=images.get("ir2"))

    def _depth_mm(self, depth: np.ndarray) -> np.ndarray:
        if self.rig.depth_scale == 0.001 or math.isclose(self.rig.depth_scale, 0.001, rel_tol=1e-6):
            return depth
        mm = np.rint(depth.astype(np.float32) * np.float32(self.rig.depth_scale * 1000.0))
        return np.clip(mm, 0, 65535).astype(np.uint16)

    # -- summary -------------------------------------------------------------------------------------------------
    def summary(self, progress: bool = True) -> RecordingSummary:
        """One pass over the whole bag: per-topic counts and rates, IR duration, emitter mode."""
        return summarise(self, progress)

    # -- plumbing ------------------------------------------------------------------------------------------------
    def _warn(self, message: str) -> None:
        self._warnings += 1
        if self._warnings <= _MAX_WARNINGS:
            log.warning(message)
        elif self._warnings == _MAX_WARNINGS + 1:
            log.warning(f"{self.path}: more warnings; further ones are not shown")

    def close(self) -> None:
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None and reader.stack is not None:
            reader.close()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_recording(path: str | Path, ir_topic: str | None = None, depth_topic: str | None = None,
                   color_topic: str | None = None, sync_tolerance: float = DEFAULT_SYNC_TOLERANCE,
                   calibration: Calibration | None = None) -> Recording:
    """Open a RealSense recording (ROS1 .bag, ROS2 folder). Topics default to the detected layout's.

    Returns a Recording with `.layout` (Layout: name and topics), `.rig` (Rig from camera_info and extrinsics),
    `.topics` (name -> TopicInfo), `.ground_truth` (Trajectory or None), `.frames()` (iterator of Frame),
    `.summary()` (one pass: rates, duration, emitter mode). Use it as a context manager to close the file.
    `calibration` (IR1's, and the colour camera's with T_ir1_color when it has them) is used when the bag has none,
    or instead of the bag's (`.ir1_calibration`, `.color_calibration`).
    Raises InputError (one line, naming the file/topic) for anything a user can fix.
    """
    return Recording(path, ir_topic=ir_topic, depth_topic=depth_topic, color_topic=color_topic,
                     sync_tolerance=sync_tolerance, calibration=calibration)




def _to_uint8(image: np.ndarray) -> np.ndarray:
    """IR as uint8: 16-bit IR (librealsense Y16 is left-aligned) keeps its high byte."""
    return image if image.dtype == np.uint8 else (image >> 8).astype(np.uint8)

