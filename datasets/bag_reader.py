"""One reader for RealSense recordings: ROS1 `.bag` and ROS2 bags (sqlite3, mcap), realsense-ros or librealsense layout.

`open_recording(path)` detects the layout, reads the rig (camera_info, extrinsics) and checks the streams; then
`Recording.frames()` streams synchronised Frames (IR1 is the master stream; depth, colour and IR2 are attached when
their stamp is within `sync_tolerance`, else None) with memory bounded by a few frames whatever the bag's length.
Every user mistake surfaces as a one-line InputError; a recoverable glitch (a malformed, out-of-order or duplicated
frame) is logged as one warning line and the frame skipped.
"""
from __future__ import annotations

import json
import logging
import math
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterator

import numpy as np

from datasets import realsense_msgs as rsm
from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.image_msgs import ImageMsg, header_stamp_ns, image_array, parse_image
from datasets.layouts import LIBREALSENSE, Layout, StreamTopics, resolve_layout
from datasets.trajectory import Trajectory, quaternion_to_rotation, read_tum

log = logging.getLogger(__name__)

DEFAULT_SYNC_TOLERANCE = 0.015  # s: under half a frame period at 30 fps, so a frame never matches two neighbours
MAX_BAD_RUN = 5                 # this many unusable IR frames in a row is a broken recording, not a glitch
_STALL_NS = 1_000_000_000       # give up waiting for a late depth/colour frame after 1 s of bag time
_MAX_PENDING = 64               # IR frames held while waiting for their partners (bounds memory)
_MAX_WARNINGS = 20
GROUND_TRUTH_FILE = "groundtruth.tum"


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording: message type and message count."""

    name: str
    msgtype: str
    count: int


@dataclass
class TopicStats:
    """What a pass over a topic measured: message count, rate (Hz, None for one message) and time span (s: header
    stamps for image topics, bag time for the others)."""

    name: str
    msgtype: str
    count: int
    rate_hz: float | None
    first: float | None
    last: float | None


@dataclass
class RecordingSummary:
    """The result of one pass over a recording, for `slam info`."""

    topics: dict[str, TopicStats]
    ir_frames: int
    duration: float
    emitter_mode: str  # on | off | alternating | mixed | unknown
    emitter_on_frames: int = 0
    emitter_off_frames: int = 0
    ir_bad_stamps: int = 0  # IR frames whose stamp repeats or goes back (frames() skips them)


@dataclass(frozen=True)
class StreamFormat:
    """An image stream as the first message shows it."""

    topic: str
    width: int
    height: int
    encoding: str


@dataclass
class _Pending:
    stamp: int
    bag_t: int
    raw: bytes
    partners: dict[str, tuple[int, bytes] | None] = field(default_factory=dict)


def _bag_error(path: Path, err: Exception) -> InputError:
    text = " ".join(str(a) for a in err.args) or type(err).__name__
    return InputError(f"{path}: cannot read bag (damaged or truncated?): {text}")


def _resolve_bag_path(path: Path) -> tuple[Path, str]:
    """(path to hand to rosbags, 'ros1' | 'ros2'); InputError for anything that cannot be a bag."""
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError(f"{path}: not a ROS2 bag folder (no metadata.yaml inside)")
        return path, "ros2"
    if path.suffix in (".mcap", ".db3") and (path.parent / "metadata.yaml").is_file():
        return path.parent, "ros2"
    with path.open("rb") as f:
        magic = f.read(13)
    if magic.startswith(b"#ROSBAG V"):
        if magic != b"#ROSBAG V2.0\n":
            raise InputError(f"{path}: unsupported ROS1 bag version {magic[9:].strip().decode(errors='replace')!r} "
                             f"(only 2.0 is readable)")
        if path.suffix != ".bag":
            raise InputError(f"{path}: looks like a ROS1 bag; rename it to end in .bag")
        return path, "ros1"
    if path.suffix in (".mcap", ".db3"):
        raise InputError(f"{path}: ROS2 storage file without its metadata.yaml beside it")
    raise InputError(f"{path}: not a bag (expected a ROS1 .bag file or a ROS2 bag folder with metadata.yaml)")


class Recording:
    """An open recording: `.layout`, `.rig`, `.topics`, `.ground_truth`, `.frames()`. Close it (or use `with`)."""

    def __init__(self, path: str | Path, ir_topic: str | None = None, depth_topic: str | None = None,
                 color_topic: str | None = None, sync_tolerance: float = DEFAULT_SYNC_TOLERANCE,
                 ir1_camera: Camera | None = None):
        from rosbags.highlevel import AnyReader

        self.path = Path(path)
        self._ir1_camera = ir1_camera
        self.ir1_calibration = "bag"  # where IR1's intrinsics came from: "bag", "given" or "given, replacing the bag's"
        self.sync_tolerance = float(sync_tolerance)
        if not self.sync_tolerance > 0:
            raise InputError(f"sync tolerance must be positive, got {sync_tolerance}")
        bag_path, self.fmt = _resolve_bag_path(self.path)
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
            index_pos = _ros1_index_pos(bag_path)
            if index_pos == 0:
                return InputError(f"{self.path}: ROS1 bag is not indexed (was the recording interrupted? "
                                  f"`rosbag reindex` repairs it)")
            if index_pos is not None and index_pos >= size:
                return InputError(f"{self.path}: truncated ROS1 bag: its index starts at byte {index_pos} but the "
                                  f"file has {size} bytes")
        return _bag_error(self.path, err)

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
                raise _bag_error(self.path, err) from None
            yield item

    def _deserialize(self, raw: bytes, msgtype: str, topic: str):
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as err:
            raise InputError(f"{self.path}: {topic}: cannot decode {msgtype} ({err})") from None

    def _camera(self, topic: str | None, role: str, firsts: dict[str, tuple[int, bytes]]) -> tuple[Camera, str]:
        """Camera from a camera_info topic; returns it with the message's frame_id."""
        if topic is None or topic not in firsts:
            stream = self._streams()[role].image
            hint = "; give IR1's with `slam run --calibration FILE`" if role == "ir" else ""
            raise InputError(f"{self.path}: no camera_info for {role} topic {stream} "
                             f"(looked for {topic or 'a camera_info topic beside it'}){hint}")
        msg = self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic)
        K = np.asarray(msg.K if hasattr(msg, "K") else msg.k, dtype=np.float64).reshape(3, 3)
        D = tuple(float(d) for d in (msg.D if hasattr(msg, "D") else msg.d))
        if not (K[0, 0] > 0 and K[1, 1] > 0) or msg.width == 0 or msg.height == 0:
            raise InputError(f"{self.path}: {topic}: camera_info is uncalibrated (fx={K[0, 0]}, fy={K[1, 1]}, "
                             f"{msg.width}x{msg.height})")
        model = rsm.ros_distortion_model(msg.distortion_model)
        if not any(D):
            model, D = "none", ()
        camera = Camera(int(msg.width), int(msg.height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                        float(K[1, 2]), model, D)
        return camera, msg.header.frame_id

    def _ir1(self, firsts: dict[str, tuple[int, bytes]]) -> tuple[Camera, str]:
        """IR1's camera and frame_id: the bag's camera_info, or the one given, which replaces the bag's."""
        topic = self._streams()["ir"].camera_info
        if self._ir1_camera is None:
            return self._camera(topic, "ir", firsts)
        if topic is None or topic not in firsts:
            self.ir1_calibration = "given"
            return self._ir1_camera, ""
        self.ir1_calibration = "given, replacing the bag's"
        return self._ir1_camera, self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic).header.frame_id

    def _read_rig(self, firsts: dict[str, tuple[int, bytes]]) -> Rig:
        streams = self._streams()
        ir1, ir1_frame = self._ir1(firsts)
        cameras: dict[str, tuple[Camera, str]] = {}
        for role in ("color", "ir2"):
            if role not in streams:
                continue
            if streams[role].camera_info not in firsts:
                self._drop_stream(role, f"no camera_info for {role} topic {streams[role].image}")
                continue
            cameras[role] = self._camera(streams[role].camera_info, role, firsts)
        rig = Rig(ir1=ir1, color=cameras.get("color", (None,))[0], ir2=cameras.get("ir2", (None,))[0])
        if self.layout.name == LIBREALSENSE:
            self._librealsense_extrinsics(rig, firsts)
        else:
            self._ros_extrinsics(rig, firsts, ir1_frame, {r: c[1] for r, c in cameras.items()})
        rig.depth_scale = self._depth_scale(firsts)
        return rig

    def _transform_from(self, topic: str, firsts) -> np.ndarray:
        msg = self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic)
        return _transform_matrix(msg)

    def _librealsense_extrinsics(self, rig: Rig, firsts) -> None:
        """tf/0 of a stream is T_stream_ref (ref = the Depth stream, whose frame is IR1's)."""
        streams = self._streams()

        def T_stream_ref(role: str) -> np.ndarray | None:
            topic = streams[role].extrinsics if role in streams else None
            return self._transform_from(topic, firsts) if topic and topic in firsts else None

        T_ir1_ref = T_stream_ref("ir")
        T_ir1_ref = np.eye(4) if T_ir1_ref is None else T_ir1_ref
        for role, attr, camera in (("color", "T_ir1_color", rig.color), ("ir2", "T_ir1_ir2", rig.ir2)):
            if camera is None:
                continue
            T = T_stream_ref(role)
            if T is None:
                self._warn(f"{self.path}: no tf/0 extrinsics for the {role} stream; identity assumed")
                continue
            setattr(rig, attr, T_ir1_ref @ np.linalg.inv(T))

    def _ros_extrinsics(self, rig: Rig, firsts, ir1_frame: str, frames: dict[str, str]) -> None:
        """realsense-ros: the extrinsics topics (T_x_depth, depth frame = IR1's), else the /tf_static tree."""
        tf_tree = None
        for role, attr, topic in (("color", "T_ir1_color", self.layout.depth_to_color),
                                  ("ir2", "T_ir1_ir2", self.layout.depth_to_ir2)):
            if role not in frames:
                continue
            if topic and topic in firsts:
                msg = self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic)
                setattr(rig, attr, np.linalg.inv(_rs2_extrinsics_matrix(msg.rotation, msg.translation)))
                continue
            if tf_tree is None:
                tf_tree = self._read_tf_static()
            T = tf_tree.lookup(ir1_frame, frames[role])
            if T is None:
                self._warn(f"{self.path}: no extrinsics between {ir1_frame or 'IR1'} and "
                           f"{frames[role] or role}; identity assumed")
                continue
            setattr(rig, attr, T)

    def _read_tf_static(self) -> "_TfTree":
        tree = _TfTree()
        topic = self.layout.tf_static
        if not topic or topic not in self.topics:
            return tree
        conns = [c for c in self._reader.connections if c.topic == topic]
        for conn, _, raw in self._messages(conns):
            msg = self._deserialize(raw, conn.msgtype, topic)
            for tf in msg.transforms:
                tree.add(tf.header.frame_id, tf.child_frame_id, _transform_matrix(tf.transform))
        return tree

    def _depth_scale(self, firsts) -> float:
        """Metres per depth unit: librealsense's image trailer or Depth Units option; realsense-ros is in mm."""
        depth = self._first_images.get("depth")
        if depth is not None and depth.depth_units:
            return float(f"{depth.depth_units:.7g}")  # a float32 on the wire: keep its 7 significant digits
        topic = self.layout.depth_units
        if topic and topic in firsts:
            value = float(self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic).data)
            if value > 0:
                return float(f"{value:.7g}")
        return 0.001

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
        ir = self._first_images["ir"]
        if (ir.width, ir.height) != (self.rig.ir1.width, self.rig.ir1.height):
            source = "camera_info" if self.ir1_calibration == "bag" else "given calibration"
            raise InputError(f"{self.path}: IR topic {self.layout.ir.image} is {ir.width}x{ir.height} but its "
                             f"{source} says {self.rig.ir1.width}x{self.rig.ir1.height}")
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
        sync = _Synchroniser(self, aux)
        role_of = {streams["ir"].image: "ir", **{topic: role for role, topic in aux.items()}}
        meta_topic = streams["ir"].metadata if streams["ir"].metadata in self.topics else None
        meta = _EmitterMetadata(self, meta_topic)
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

    def _assemble(self, pending: _Pending, meta: "_EmitterMetadata", sync: "_Synchroniser") -> Frame | None:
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
        from tqdm import tqdm

        ir_topic = self.layout.ir.image
        image_topics = {s.image for s in self._streams().values()}
        meta_topic = self.layout.ir.metadata if self.layout.ir.metadata in self.topics else None
        meta = _EmitterMetadata(self, meta_topic, keep=None)
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        count: dict[str, int] = dict.fromkeys(self.topics, 0)
        ir_keys: list[tuple[int, int]] = []
        order = _StampOrder(self)
        total = sum(t.count for t in self.topics.values())
        bar = tqdm(total=total, unit="msg", desc=f"scanning {self.path.name}", leave=False,
                   disable=None if progress else True)  # None: shown on a terminal only
        for conn, bag_t, raw in self._messages(self._reader.connections):
            bar.update()
            name = conn.topic
            count[name] += 1
            t = bag_t
            if name in image_topics:
                try:
                    t = header_stamp_ns(raw, self._cdr)
                except InputError:
                    continue
                if name == ir_topic:
                    if not order.accept(t):
                        continue
                    ir_keys.append((bag_t, t))
            elif name == meta_topic:
                meta.add(raw, bag_t)
            first[name] = min(first.get(name, t), t)
            last[name] = max(last.get(name, t), t)
        bar.close()
        stats = {}
        for name, info in self.topics.items():
            n = count[name]
            span = (last[name] - first[name]) / 1e9 if name in first else 0.0
            rate = (n - 1) / span if n >= 2 and span > 0 else None
            stats[name] = TopicStats(name, info.msgtype, n, rate, first[name] / 1e9 if name in first else None,
                                     last[name] / 1e9 if name in first else None)
        flags = [meta.emitter(b, s) for b, s in ir_keys]
        ir_stats = stats[ir_topic]
        duration = (ir_stats.last - ir_stats.first) if ir_keys else 0.0
        return RecordingSummary(stats, len(ir_keys), duration, _emitter_mode(flags),
                                sum(f is True for f in flags), sum(f is False for f in flags), order.skipped)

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
                   ir1_camera: Camera | None = None) -> Recording:
    """Open a RealSense recording (ROS1 .bag, ROS2 folder). Topics default to the detected layout's.

    Returns a Recording with `.layout` (Layout: name and topics), `.rig` (Rig from camera_info and extrinsics),
    `.topics` (name -> TopicInfo), `.ground_truth` (Trajectory or None), `.frames()` (iterator of Frame),
    `.summary()` (one pass: rates, duration, emitter mode). Use it as a context manager to close the file.
    `ir1_camera` is IR1's calibration when the bag has none, or to use instead of the bag's (`.ir1_calibration`).
    Raises InputError (one line, naming the file/topic) for anything a user can fix.
    """
    return Recording(path, ir_topic=ir_topic, depth_topic=depth_topic, color_topic=color_topic,
                     sync_tolerance=sync_tolerance, ir1_camera=ir1_camera)


class _Synchroniser:
    """IR1-master timestamp matching over the bag's message stream, holding only the frames still undecided.

    An IR frame is released once every partner stream has shown a stamp past its tolerance window (or 1 s of bag
    time passed, or the bag ended); it then gets, per partner stream, the nearest frame within the tolerance.
    """

    def __init__(self, recording: Recording, aux: dict[str, str]):
        self.rec = recording
        self.tol = int(round(recording.sync_tolerance * 1e9))
        self.aux = aux
        self.buffers: dict[str, deque[tuple[int, bytes]]] = {role: deque() for role in aux}
        self.newest: dict[str, int] = {}
        self.pending: deque[_Pending] = deque()
        self.order = _StampOrder(recording)
        self.decode_run = 0  # undecodable IR messages in a row
        self.emitted = 0

    def bad(self, role: str, message: str) -> None:
        if role != "ir":
            self.rec._warn(message)
            return
        self.decode_run += 1
        if self.decode_run >= MAX_BAD_RUN:
            raise InputError(f"{self.rec.path}: {MAX_BAD_RUN} IR frames in a row are unusable; last: {message}")
        self.rec._warn(message)

    def good(self) -> None:
        self.decode_run = 0

    def add_ir(self, stamp: int, bag_t: int, raw: bytes) -> None:
        if self.order.accept(stamp):
            self.pending.append(_Pending(stamp, bag_t, raw))

    def add_aux(self, role: str, stamp: int, raw: bytes) -> None:
        buf = self.buffers[role]
        buf.append((stamp, raw))
        self.newest[role] = max(self.newest.get(role, stamp), stamp)
        while len(buf) > _MAX_PENDING or (buf and buf[0][0] < self.newest[role] - _STALL_NS):
            buf.popleft()

    def ready(self, bag_now: int | None) -> Iterator[_Pending]:
        """Release decided IR frames; bag_now None means the bag has ended (release everything)."""
        while self.pending:
            head = self.pending[0]
            if bag_now is not None and len(self.pending) <= _MAX_PENDING:
                waiting = any(self.newest.get(role, -1) <= head.stamp + self.tol for role in self.aux)
                stalled = bag_now - head.bag_t > _STALL_NS
                if (waiting and not stalled) or bag_now <= head.bag_t:
                    return
            self.pending.popleft()
            for role, buf in self.buffers.items():
                head.partners[role] = self._nearest(buf, head.stamp)
                while buf and buf[0][0] < head.stamp - self.tol:
                    buf.popleft()
            yield head

    def _nearest(self, buf: deque[tuple[int, bytes]], stamp: int) -> tuple[int, bytes] | None:
        best = None
        for s, raw in buf:
            d = abs(s - stamp)
            if d <= self.tol and (best is None or d < abs(best[0] - stamp)):
                best = (s, raw)
        return best


class _StampOrder:
    """IR stamps must increase: a repeated or backward stamp is skipped with a warning, MAX_BAD_RUN in a row is an
    InputError (a clock reset or concatenated recordings, not a glitch); long gaps are reported as dropped frames."""

    def __init__(self, recording: Recording):
        self.rec = recording
        self.last: int | None = None
        self.run = 0
        self.skipped = 0
        self.gaps: deque[int] = deque(maxlen=31)

    def accept(self, stamp: int) -> bool:
        topic = self.rec.layout.ir.image
        if self.last is not None and stamp <= self.last:
            kind = "duplicated" if stamp == self.last else "out-of-order"
            message = (f"{self.rec.path}: {topic}: {kind} timestamp {stamp / 1e9:.6f} s "
                       f"(previous {self.last / 1e9:.6f} s)")
            self.run += 1
            self.skipped += 1
            if self.run >= MAX_BAD_RUN:
                raise InputError(f"{message}: {MAX_BAD_RUN} IR frames in a row out of order or duplicated")
            self.rec._warn(f"{message}; frame skipped")
            return False
        self.run = 0
        if self.last is not None:
            gap = stamp - self.last
            period = sorted(self.gaps)[len(self.gaps) // 2] if len(self.gaps) >= 5 else None
            if period and gap > 1.8 * period:
                self.rec._warn(f"{self.rec.path}: {topic}: about {round(gap / period) - 1} IR frame(s) dropped "
                               f"before t={stamp / 1e9:.6f} s (gap {gap / 1e6:.1f} ms)")
            else:
                self.gaps.append(gap)
        self.last = stamp
        return True


class _EmitterMetadata:
    """Per-frame emitter state: librealsense KeyValue metadata (matched by bag time) or the ROS2 wrapper's JSON
    Metadata (matched by header stamp). Keeps only the emitter keys of the latest `keep` frames (None: all)."""

    _KEYS = ("frame_emitter_mode", "frame_laser_power_mode", "frame_laser_power")

    def __init__(self, recording: Recording, topic: str | None, keep: int | None = 256):
        self.rec = recording
        self.topic = topic
        self.keep = keep
        self.msgtype = recording.topics[topic].msgtype if topic else None
        self.by_bag_time: dict[int, dict[str, str]] = {}
        self.by_stamp: dict[int, bool | None] = {}

    def add(self, raw: bytes, bag_t: int) -> None:
        try:
            if self.msgtype == "diagnostic_msgs/msg/KeyValue":
                key, value = _parse_key_value(raw, self.rec._cdr)
                key = _norm_key(key)
                if key in self._KEYS:
                    self.by_bag_time.setdefault(bag_t, {})[key] = value
                    _trim(self.by_bag_time, self.keep)
            elif self.msgtype == rsm.METADATA_ROS2:
                stamp, text = _parse_json_metadata(raw, self.rec._cdr)
                values = {_norm_key(k): str(v) for k, v in json.loads(text).items()}
                self.by_stamp[stamp] = _emitter_from(values)
                _trim(self.by_stamp, self.keep)
        except (ValueError, IndexError, AttributeError) as err:
            self.rec._warn(f"{self.rec.path}: {self.topic}: unreadable metadata message ({err}); ignored")

    def emitter(self, bag_t: int, stamp: int) -> bool | None:
        if bag_t in self.by_bag_time:
            return _emitter_from(self.by_bag_time[bag_t])
        return self.by_stamp.get(stamp)


def _trim(d: dict, keep: int | None) -> None:
    while keep is not None and len(d) > keep:
        del d[next(iter(d))]


def _norm_key(key: str) -> str:
    return key.strip().lower().replace(" ", "_")


def _emitter_from(values: dict[str, str]) -> bool | None:
    """Emitter on/off from metadata: Frame Emitter Mode, else Laser Power Mode, else Laser Power > 0."""
    try:
        for key in ("frame_emitter_mode", "frame_laser_power_mode"):
            if key in values:
                return float(values[key]) != 0
        if "frame_laser_power" in values:
            return float(values["frame_laser_power"]) > 0
    except ValueError:
        return None
    return None


def _emitter_mode(flags: list[bool | None]) -> str:
    known = [f for f in flags if f is not None]
    if not known:
        return "unknown"
    if all(known):
        return "on"
    if not any(known):
        return "off"
    flips = sum(a != b for a, b in zip(known, known[1:]))
    return "alternating" if flips >= 0.8 * (len(known) - 1) else "mixed"


def _string_at(buf: memoryview, pos: int, cdr: bool) -> tuple[str, int]:
    if cdr:
        pos += (-(pos - 4)) % 4
    n = int.from_bytes(buf[pos:pos + 4], "little")
    start, end = pos + 4, pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past the message")
    text = bytes(buf[start:end])
    if cdr and text.endswith(b"\0"):
        text = text[:-1]
    return text.decode("utf-8", "replace"), end


def _parse_key_value(raw: bytes, cdr: bool) -> tuple[str, str]:
    buf = memoryview(raw)
    key, pos = _string_at(buf, 4 if cdr else 0, cdr)
    value, _ = _string_at(buf, pos, cdr)
    return key, value


def _parse_json_metadata(raw: bytes, cdr: bool) -> tuple[int, str]:
    stamp = header_stamp_ns(raw, cdr)
    buf = memoryview(raw)
    pos = 4 + 8 if cdr else 12
    _, pos = _string_at(buf, pos, cdr)  # frame_id
    text, _ = _string_at(buf, pos, cdr)
    return stamp, text


def _to_uint8(image: np.ndarray) -> np.ndarray:
    """IR as uint8: 16-bit IR (librealsense Y16 is left-aligned) keeps its high byte."""
    return image if image.dtype == np.uint8 else (image >> 8).astype(np.uint8)


def _transform_matrix(tf) -> np.ndarray:
    """geometry_msgs/Transform → 4×4."""
    T = np.eye(4)
    q = tf.rotation
    T[:3, :3] = quaternion_to_rotation(np.array([q.x, q.y, q.z, q.w]))[0]
    T[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
    return T


def _rs2_extrinsics_matrix(rotation, translation) -> np.ndarray:
    """rs2_extrinsics (column-major rotation, p_to = R p_from + t) → 4×4 T_to_from."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3).T
    T[:3, 3] = np.asarray(translation, dtype=np.float64)
    return T


class _TfTree:
    """Static transforms parent → child (T_parent_child); lookup(a, b) chains them into T_a_b."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, T_parent_child: np.ndarray) -> None:
        self.parent[child.lstrip("/")] = (parent.lstrip("/"), T_parent_child)

    def _to_root(self, frame: str) -> tuple[str, np.ndarray]:
        T = np.eye(4)
        seen = set()
        while frame in self.parent and frame not in seen:
            seen.add(frame)
            parent, T_pc = self.parent[frame]
            T = T_pc @ T
            frame = parent
        return frame, T

    def lookup(self, a: str, b: str) -> np.ndarray | None:
        a, b = a.lstrip("/"), b.lstrip("/")
        if not a or not b:
            return None
        root_a, T_root_a = self._to_root(a)
        root_b, T_root_b = self._to_root(b)
        if root_a != root_b:
            return None
        return np.linalg.inv(T_root_a) @ T_root_b


def _ros1_index_pos(path: Path) -> int | None:
    """index_pos from a ROS1 bag header, to tell a truncated bag from other damage (None if unreadable)."""
    try:
        with path.open("rb") as f:
            f.seek(13)
            header_len = int.from_bytes(f.read(4), "little")
            header = f.read(header_len)
        pos = 0
        while pos + 4 <= len(header):
            n = int.from_bytes(header[pos:pos + 4], "little")
            field_ = header[pos + 4:pos + 4 + n]
            name, _, value = field_.partition(b"=")
            if name == b"index_pos" and len(value) == 8:
                return int.from_bytes(value, "little")
            pos += 4 + n
    except OSError:
        return None
    return None
