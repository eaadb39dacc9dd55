"""Streaming writer of RealSense recordings: Frames in, a realsense-ros or librealsense bag (ROS1 or ROS2 mcap) out.

Used by `slam sim` and `slam denoise`. The librealsense layout is what realsense-viewer records (file version 4,
static topics at 1 ns, StreamInfo, camera_info, tf/0, per-frame metadata, sensor options), so pyrealsense2 plays
our bags back without a camera. ROS1 output is uncompressed (librealsense cannot read rosbags' LZ4/BZ2 chunks).
Output is atomic: the bag appears at `path` only when the writer closes without error.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Mapping, Sequence

import numpy as np

from datasets import realsense_msgs as rsm
from datasets.atomic import atomic_path
from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.image_msgs import encoding_for, serialize_image
from datasets.layouts import (
    GROUND_TRUTH_TOPIC, LIBREALSENSE, LRS_COLOR, LRS_DEPTH, LRS_IR, LRS_IR2, REALSENSE_ROS, Layout, StreamTopics,
    librealsense_stream, realsense_ros_layout,
)
from datasets.trajectory import rotation_to_quaternion

STATIC_NS = 1  # realsense-viewer stamps file/device/stream descriptions at ros::TIME_MIN = 1 ns
FIRST_FRAME_NS = 1_000_000  # librealsense layout: bag time of the first frame (recorder time starts near 0)

# Optical frame of camera_link (x forward, y left, z up) → optical (x right, y down, z forward): T_link_optical.
_T_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class BagWriter:
    """Write Frames (and ground truth) to a bag as they come; memory stays flat whatever the length.

    path: `.bag` file (fmt='ros1') or bag folder (fmt='ros2', mcap storage). rig: intrinsics and extrinsics, written
    once as camera_info / extrinsics / tf_static. extra_image_topics: further IR1-aligned images (e.g. a denoised
    stream) that `write(frame, extra_images={topic: image})` stores beside the frame, with IR1's camera_info.
    depth_units_trailer (librealsense layout): append the 4-byte depth unit librealsense >= 2.49 puts on each Image.
    laser_power: the emitter power (0-360 mW) written in metadata and options for emitter-on frames.
    streams: which of a Frame's images to store, of "ir", "depth", "color", "ir2" (default: IR1 and depth, plus
    colour and IR2 where the rig has those cameras). The bag describes those the first frame carries (a described
    stream that never delivers stalls librealsense's player), and later frames store only those.
    compression: 'bz2' or 'lz4' chunk compression (ROS1 realsense-ros only; used for the small bundled sample).
    """

    def __init__(self, path: str | Path, rig: Rig, layout: str = REALSENSE_ROS, fmt: rsm.Format = "ros1",
                 extra_image_topics: Sequence[str] = (), fps: float = 30.0, namespace: str | None = None,
                 depth_units_trailer: bool = True, laser_power: float = 150.0, start_time: float | None = None,
                 streams: Sequence[str] | None = None, device_name: str = "Intel RealSense D455",
                 serial_number: str = "000000000000", compression: str | None = None):
        if layout not in (REALSENSE_ROS, LIBREALSENSE):
            raise ValueError(f"unknown layout {layout!r}: expected {REALSENSE_ROS!r} or {LIBREALSENSE!r}")
        if fmt not in ("ros1", "ros2"):
            raise ValueError(f"unknown bag format {fmt!r}: expected 'ros1' or 'ros2'")
        if compression not in (None, "bz2", "lz4"):
            raise ValueError(f"unknown compression {compression!r}: expected None, 'bz2' or 'lz4'")
        if compression and (layout == LIBREALSENSE or fmt != "ros1"):
            raise ValueError("chunk compression is for ROS1 realsense-ros bags only (librealsense cannot read it)")
        self.compression = compression
        self.path = Path(path)
        if fmt == "ros1" and self.path.suffix != ".bag":
            raise InputError(f"{self.path}: a ROS1 bag must be a file ending in .bag")
        if fmt == "ros2" and self.path.suffix in (".bag", ".mcap", ".db3"):
            raise InputError(f"{self.path}: a ROS2 bag is a folder; give a name without the {self.path.suffix} suffix")
        self.rig, self.layout, self.fmt, self.fps = rig, layout, fmt, float(fps)
        if streams is None:
            streams = ["ir", "depth"] + ["color"] * (rig.color is not None) + ["ir2"] * (rig.ir2 is not None)
        self.streams = frozenset(streams)
        if not self.streams <= {"ir", "depth", "color", "ir2"} or "ir" not in self.streams:
            raise ValueError(f"streams {sorted(self.streams)}: must include 'ir' and be among ir, depth, color, ir2")
        if ("color" in self.streams and rig.color is None) or ("ir2" in self.streams and rig.ir2 is None):
            raise ValueError("streams include a camera the rig does not have")
        self.extra_image_topics = tuple(extra_image_topics)
        self.depth_units_trailer = depth_units_trailer and layout == LIBREALSENSE
        self.laser_power = float(laser_power)
        self.device_name, self.serial_number = device_name, serial_number
        self.typestore = rsm.typestore_for(fmt)
        self._cdr = fmt == "ros2"
        if layout == REALSENSE_ROS:
            ns = namespace if namespace is not None else ("/camera/camera" if fmt == "ros2" else "/camera")
            self.topics = realsense_ros_layout(ns)
            self._frame_prefix = ns.strip("/").split("/")[-1] + "_"
        else:
            self.topics = _librealsense_write_layout()
            self._frame_prefix = ""
        self._t0_ns = None if start_time is None else _ns(start_time)
        self._stack = ExitStack()
        self._writer = None
        self._connections: dict[str, object] = {}
        self._described: frozenset[str] | None = None  # streams the bag describes, fixed by the first frame
        self._closed = False

    # -- lifecycle ---------------------------------------------------------------------------------------------
    def __enter__(self) -> "BagWriter":
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """On success or Ctrl-C the bag is finished and kept (a valid, shorter recording); on an error it is not."""
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self._abort(exc_type, exc, tb)

    def open(self) -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin, Writer as Writer2

        try:
            if self.fmt == "ros1":
                tmp = self._stack.enter_context(atomic_path(self.path))
                self._writer = Writer1(tmp)
                if self.compression:
                    self._writer.set_compression(Writer1.CompressionFormat[self.compression.upper()])
            else:
                tmp = self._stack.enter_context(_atomic_dir(self.path))
                self._writer = Writer2(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except OSError as err:
            self._stack.close()
            raise InputError(f"{self.path}: cannot write the bag here: {err.strerror or err}") from None

    def close(self) -> None:
        """Finish the bag (index, metadata) and move it into place."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None:
            if self._described is None and self.layout == LIBREALSENSE:  # no frame came: describe the declared
                self._described = self.streams
                self._write_librealsense_static()
            self._writer.close()
        self._stack.close()

    def _abort(self, exc_type, exc, tb) -> None:
        self._closed = True
        if self._writer is not None and hasattr(self._writer, "abort"):
            self._writer.abort()
        elif self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # the partial bag is deleted below either way
                pass
        self._stack.__exit__(exc_type, exc, tb)

    # -- public writing API ------------------------------------------------------------------------------------
    def write(self, frame: Frame, extra_images: Mapping[str, np.ndarray] | None = None,
              metadata: Mapping[str, float] | None = None) -> None:
        """Write one Frame: IR1 (uint8), depth (uint16 mm, IR1-aligned), colour (RGB), IR2, and any extra images.

        metadata: librealsense per-frame values to record (e.g. {"Actual Exposure": 8500, "Gain Level": 16});
        the emitter keys come from `frame.emitter_on`.
        """
        if self._writer is None:
            raise RuntimeError("BagWriter is not open: use it as a context manager")
        extra_images = dict(extra_images or {})
        unknown = set(extra_images) - set(self.extra_image_topics)
        if unknown:
            raise ValueError(f"extra images {sorted(unknown)} were not declared in extra_image_topics")
        stamp = _ns(frame.t)
        if self._t0_ns is None:
            self._t0_ns = stamp
        images = {"ir": frame.ir, "depth": frame.depth, "color": frame.color, "ir2": frame.ir2}
        if self._described is None:
            self._described = frozenset(r for r in self.streams if images[r] is not None)
            if self.layout == LIBREALSENSE:
                self._write_librealsense_static()
            else:
                self._write_realsense_ros_static(stamp)
        bag_t = self._bag_time(stamp)
        targets = {"ir": (self.topics.ir, self.rig.ir1), "depth": (self.topics.depth, self.rig.ir1),
                   "color": (self.topics.color, self.rig.color), "ir2": (self.topics.ir2, self.rig.ir2)}
        for role, (topics, camera) in targets.items():
            if images[role] is not None and role in self._described:
                self._write_stream(role, topics, camera, images[role], stamp, bag_t, frame, metadata)
        for topic, image in extra_images.items():
            self._write_extra(topic, image, stamp, bag_t, frame.index)

    def write_ground_truth(self, t: float, T_world_cam: np.ndarray) -> None:
        """Write one ground-truth pose of IR1 (geometry_msgs/PoseStamped on /ground_truth/pose, frame 'world')."""
        if self._writer is None:
            raise RuntimeError("BagWriter is not open: use it as a context manager")
        stamp = _ns(t)
        if self._t0_ns is None:
            self._t0_ns = stamp
        T = np.asarray(T_world_cam, dtype=np.float64)
        ts = self.typestore.types
        q = rotation_to_quaternion(T[:3, :3])[0]
        pose = ts["geometry_msgs/msg/Pose"](
            ts["geometry_msgs/msg/Point"](*map(float, T[:3, 3])),
            ts["geometry_msgs/msg/Quaternion"](*map(float, q)),
        )
        msg = ts["geometry_msgs/msg/PoseStamped"](self._header(stamp, "world"), pose)
        self._put(GROUND_TRUTH_TOPIC, "geometry_msgs/msg/PoseStamped", self._bag_time(stamp), msg)

    # -- streams -----------------------------------------------------------------------------------------------
    def _write_stream(self, role: str, topics: StreamTopics, camera: Camera, image: np.ndarray, stamp: int,
                      bag_t: int, frame: Frame, metadata: Mapping[str, float] | None) -> None:
        if image.shape[:2] != (camera.height, camera.width):
            raise ValueError(f"{role} image is {image.shape[1]}x{image.shape[0]} but the rig's camera is "
                             f"{camera.width}x{camera.height}")
        if role == "depth" and image.dtype != np.uint16:
            raise ValueError(f"depth must be uint16 millimetres, got {image.dtype}")
        lrs = self.layout == LIBREALSENSE
        if role == "depth" and lrs and not math.isclose(self.rig.depth_scale, 0.001, rel_tol=1e-6):
            # librealsense stores depth in the sensor's units (Depth Units option); realsense-ros always in mm
            image = np.clip(np.rint(image * (0.001 / self.rig.depth_scale)), 0, 65535).astype(np.uint16)
        encoding = encoding_for(image, mono8="8UC1" if lrs else "mono8", mono16="mono16" if lrs else "16UC1")
        if lrs:
            trailer = None
            if self.depth_units_trailer:
                trailer = float(self.rig.depth_scale) if role == "depth" else 0.0
            raw = serialize_image(image, stamp, "1" if trailer is not None else "", encoding, self._cdr,
                                  seq=frame.index, depth_units=trailer)
            self._put_raw(topics.image, "sensor_msgs/msg/Image", bag_t, raw)
            self._write_librealsense_metadata(role, topics.metadata, stamp, bag_t, frame, metadata)
            return
        frame_id = self._optical_frame(role)
        raw = serialize_image(image, stamp, frame_id, encoding, self._cdr, seq=frame.index)
        self._put_raw(topics.image, "sensor_msgs/msg/Image", bag_t, raw)
        self._put(topics.camera_info, "sensor_msgs/msg/CameraInfo", bag_t,
                  self._camera_info(camera, stamp, frame_id, self._projection_tx(role, camera)))
        if frame.emitter_on is not None and role in ("ir", "ir2", "depth"):
            # the ROS2 wrapper's metadata: rs2 metadata names in lower_snake_case, as one JSON object
            values = {"frame_number": frame.index, "frame_timestamp": round(frame.t * 1e3, 3),
                      "frame_emitter_mode": int(frame.emitter_on),
                      "frame_laser_power": round(self.laser_power) if frame.emitter_on else 0}
            values.update({k.strip().lower().replace(" ", "_"): v for k, v in (metadata or {}).items()})
            msg = self.typestore.types[rsm.METADATA_ROS2](self._header(stamp, frame_id), json.dumps(values))
            self._put(topics.metadata, rsm.METADATA_ROS2, bag_t, msg)

    def _write_extra(self, topic: str, image: np.ndarray, stamp: int, bag_t: int, index: int) -> None:
        camera = self.rig.ir1
        if image.shape[:2] != (camera.height, camera.width):
            raise ValueError(f"{topic}: image is {image.shape[1]}x{image.shape[0]}, IR1 is {camera.width}x{camera.height}")
        frame_id = self._optical_frame("ir")
        self._put_raw(topic, "sensor_msgs/msg/Image", bag_t,
                      serialize_image(image, stamp, frame_id, encoding_for(image), self._cdr, seq=index))
        info_topic = topic.rsplit("/", 1)[0] + "/camera_info"
        if self.layout == REALSENSE_ROS and info_topic != self.topics.ir.camera_info:
            self._put(info_topic, "sensor_msgs/msg/CameraInfo", bag_t, self._camera_info(camera, stamp, frame_id))

    def _write_librealsense_metadata(self, role: str, topic: str, stamp: int, bag_t: int, frame: Frame,
                                     metadata: Mapping[str, float] | None) -> None:
        values: dict[str, str] = {
            rsm.MD_SYSTEM_TIME: f"{stamp / 1e6:.6f}",
            rsm.MD_TIMESTAMP_DOMAIN: "Global Time",
            rsm.MD_FRAME_COUNTER: str(frame.index),
            rsm.MD_FRAME_TIMESTAMP: str(round(stamp / 1e3)),  # µs, as the device reports it
        }
        if frame.emitter_on is not None and role != "color":
            values[rsm.MD_LASER_POWER] = str(round(self.laser_power))
            values[rsm.MD_LASER_POWER_MODE] = str(int(frame.emitter_on))
            values[rsm.MD_EMITTER_MODE] = str(int(frame.emitter_on))
        for key, value in (metadata or {}).items():
            values[key] = str(round(value)) if float(value).is_integer() else str(value)
        KeyValue = self.typestore.types["diagnostic_msgs/msg/KeyValue"]
        for key, value in values.items():
            self._put(topic, "diagnostic_msgs/msg/KeyValue", bag_t, KeyValue(key, value))

    # -- static descriptions -----------------------------------------------------------------------------------
    def _write_realsense_ros_static(self, stamp: int) -> None:
        """tf_static (camera_link → optical frames) and the wrapper's extrinsics topics, once, at the first frame."""
        ts = self.typestore.types
        link = f"{self._frame_prefix}link"
        T_link_ir1 = _T_LINK_OPTICAL
        children = {self._optical_frame("ir"): T_link_ir1, self._optical_frame("depth"): T_link_ir1}
        if "color" in self._described:
            children[self._optical_frame("color")] = T_link_ir1 @ self.rig.T_ir1_color
        if "ir2" in self._described:
            children[self._optical_frame("ir2")] = T_link_ir1 @ self.rig.T_ir1_ir2
        transforms = [ts["geometry_msgs/msg/TransformStamped"](self._header(stamp, link), child, self._transform(T))
                      for child, T in children.items()]
        self._put(self.topics.tf_static, rsm.TF_MESSAGE, stamp, ts[rsm.TF_MESSAGE](transforms))
        pairs = [(self.topics.depth_to_color, "color", self.rig.T_ir1_color),
                 (self.topics.depth_to_ir2, "ir2", self.rig.T_ir1_ir2)]
        for topic, role, T_ir1_x in pairs:
            if role not in self._described:
                continue
            T_x_depth = np.linalg.inv(T_ir1_x)  # rs2 extrinsics depth→x: p_x = R p_depth + t
            rotation = T_x_depth[:3, :3].T.reshape(9).copy()  # column-major
            translation = T_x_depth[:3, 3].copy()
            if self.fmt == "ros1":
                msg = ts[rsm.EXTRINSICS_ROS1](self._header(stamp, self._optical_frame("depth")), rotation, translation)
                self._put(topic, rsm.EXTRINSICS_ROS1, stamp, msg)
            else:
                self._put(topic, rsm.EXTRINSICS_ROS2, stamp, ts[rsm.EXTRINSICS_ROS2](rotation, translation))

    def _write_librealsense_static(self) -> None:
        """What realsense-viewer writes before the first frame: version, device/sensor info, options, streams."""
        ts = self.typestore.types
        KeyValue, String, Float32 = (ts["diagnostic_msgs/msg/KeyValue"], ts["std_msgs/msg/String"],
                                     ts["std_msgs/msg/Float32"])
        self._put("/file_version", "std_msgs/msg/UInt32", STATIC_NS,
                  ts["std_msgs/msg/UInt32"](rsm.LIBREALSENSE_FILE_VERSION))
        device_info = {"Name": self.device_name, "Serial Number": self.serial_number,
                       "Firmware Version": "5.13.0.50", "Physical Port": "simulated", "Product Id": "0B5C",
                       "Product Line": "D400", "Usb Type Descriptor": "3.2"}
        for key, value in device_info.items():
            self._put("/device_0/info", "diagnostic_msgs/msg/KeyValue", STATIC_NS, KeyValue(key, value))
        sensors = {0: rsm.STEREO_SENSOR_NAME}
        if "color" in self._described:
            sensors[1] = rsm.COLOR_SENSOR_NAME
        for index, name in sensors.items():
            for key, value in {"Name": name, "Serial Number": self.serial_number}.items():
                self._put(f"/device_0/sensor_{index}/info", "diagnostic_msgs/msg/KeyValue", STATIC_NS,
                          KeyValue(key, value))
        options = {"Depth_Units": (float(self.rig.depth_scale), "Number of meters represented by a single depth unit"),
                   "Emitter_Enabled": (1.0, "Emitter select, 0-disable all emitters, 1-enable laser"),
                   "Laser_Power": (self.laser_power, "Manual laser power in mw. applicable only when laser power mode is set to Manual")}
        for name, (value, description) in options.items():
            prefix = f"/device_0/sensor_0/option/{name}"
            self._put(f"{prefix}/value", "std_msgs/msg/Float32", STATIC_NS, Float32(value))
            self._put(f"{prefix}/description", "std_msgs/msg/String", STATIC_NS, String(description))
        T_ref = np.eye(4)  # the reference stream is Depth, whose frame is IR1's
        streams = [(self.topics.ir, self.rig.ir1, "8UC1", T_ref)]
        if "depth" in self._described:
            streams.append((self.topics.depth, self.rig.ir1, "mono16", T_ref))
        if "ir2" in self._described:
            streams.append((self.topics.ir2, self.rig.ir2, "8UC1", np.linalg.inv(self.rig.T_ir1_ir2)))
        if "color" in self._described:
            streams.append((self.topics.color, self.rig.color, "rgb8", np.linalg.inv(self.rig.T_ir1_color)))
        StreamInfo = ts[rsm.STREAM_INFO]
        for topics, camera, encoding, T_stream_ref in streams:
            stream_prefix = topics.image.rsplit("/image/", 1)[0]
            self._put(f"{stream_prefix}/info", rsm.STREAM_INFO, STATIC_NS,
                      StreamInfo(int(round(self.fps)), encoding, True))
            info = self._camera_info(camera, 0, "", 0.0, rsm.librealsense_distortion_model(camera.distortion_model))
            self._put(topics.camera_info, "sensor_msgs/msg/CameraInfo", STATIC_NS, info)
            self._put(topics.extrinsics, "geometry_msgs/msg/Transform", STATIC_NS, self._transform(T_stream_ref))

    # -- message helpers ---------------------------------------------------------------------------------------
    def _bag_time(self, stamp: int) -> int:
        if self.layout == REALSENSE_ROS:
            if stamp < 0:
                raise ValueError(f"timestamp {stamp / 1e9} s is negative; bags store times >= 0")
            return stamp
        rel = stamp - self._t0_ns
        if rel < -FIRST_FRAME_NS + STATIC_NS:
            raise ValueError(f"timestamp {stamp / 1e9} s is before the recording's start {self._t0_ns / 1e9} s")
        return FIRST_FRAME_NS + rel

    def _optical_frame(self, role: str) -> str:
        name = {"ir": "infra1", "ir2": "infra2", "depth": "depth", "color": "color"}[role]
        return f"{self._frame_prefix}{name}_optical_frame"

    def _projection_tx(self, role: str, camera: Camera) -> float:
        """P[0,3] of IR2's camera_info: −fx·baseline (the ROS stereo convention); 0 for the other streams."""
        if role != "ir2":
            return 0.0
        return float(camera.fx * np.linalg.inv(self.rig.T_ir1_ir2)[0, 3])

    def _header(self, stamp: int, frame_id: str):
        ts = self.typestore.types
        sec, nsec = divmod(int(stamp), 1_000_000_000)
        time = ts["builtin_interfaces/msg/Time"](sec, nsec)
        if self.fmt == "ros1":
            return ts["std_msgs/msg/Header"](0, time, frame_id)
        return ts["std_msgs/msg/Header"](time, frame_id)

    def _camera_info(self, camera: Camera, stamp: int, frame_id: str, tx: float = 0.0,
                     distortion_model: str | None = None):
        ts = self.typestore.types
        K = np.array([camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1], dtype=np.float64)
        P = np.array([camera.fx, 0, camera.cx, tx, 0, camera.fy, camera.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        D = np.array(camera.distortion if camera.distortion else [0.0] * 5, dtype=np.float64)
        model = distortion_model or (camera.distortion_model if camera.distortion_model != "none" else "plumb_bob")
        roi = ts["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
        return ts["sensor_msgs/msg/CameraInfo"](self._header(stamp, frame_id), camera.height, camera.width, model,
                                                D, K, np.eye(3).reshape(9), P, 0, 0, roi)

    def _transform(self, T: np.ndarray):
        ts = self.typestore.types
        q = rotation_to_quaternion(T[:3, :3])[0]
        return ts["geometry_msgs/msg/Transform"](ts["geometry_msgs/msg/Vector3"](*map(float, T[:3, 3])),
                                                 ts["geometry_msgs/msg/Quaternion"](*map(float, q)))

    def _connection(self, topic: str, msgtype: str):
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._connections[topic] = conn
        return conn

    def _put(self, topic: str, msgtype: str, bag_t: int, msg) -> None:
        serialize = self.typestore.serialize_cdr if self._cdr else self.typestore.serialize_ros1
        self._put_raw(topic, msgtype, bag_t, bytes(serialize(msg, msgtype)))

    def _put_raw(self, topic: str, msgtype: str, bag_t: int, raw: bytes) -> None:
        self._writer.write(self._connection(topic, msgtype), int(bag_t), raw)


def _librealsense_write_layout() -> Layout:
    """The D4xx numbering realsense-viewer uses: Stereo Module = sensor_0 (IR1, IR2, depth), RGB Camera = sensor_1."""
    return Layout(name=LIBREALSENSE, ir=librealsense_stream(0, LRS_IR), depth=librealsense_stream(0, LRS_DEPTH),
                  color=librealsense_stream(1, LRS_COLOR), ir2=librealsense_stream(0, LRS_IR2),
                  depth_units="/device_0/sensor_0/option/Depth_Units/value", ground_truth=GROUND_TRUTH_TOPIC)


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


class _atomic_dir:
    """Context manager: yield a fresh path for a bag folder; on success swap it in for `path`, else delete it."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp_parent = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent))
        return self.tmp_parent / self.path.name  # rosbags names the storage file after the folder

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                old = None
                if self.path.exists() or self.path.is_symlink():
                    old = self.tmp_parent / ".replaced"
                    os.replace(self.path, old)
                os.replace(self.tmp_parent / self.path.name, self.path)
        finally:
            shutil.rmtree(self.tmp_parent, ignore_errors=True)
