"""The rig a recording describes: IR1 and colour (from their camera_info, or the ones given), IR2, their
extrinsics (librealsense tf/0, realsense-ros extrinsics topics or the /tf_static tree) and the depth unit.

A mixin of datasets.bag_reader.Recording: it reads the first messages the Recording gathered.
"""
from __future__ import annotations

import numpy as np

from datasets import realsense_msgs as rsm
from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.layouts import LIBREALSENSE
from datasets.trajectory import quaternion_to_rotation


class RigReader:
    """Recording's rig reading (`_read_rig`), from the first message of each static topic."""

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
        if self._calibration is None:
            return self._camera(topic, "ir", firsts)
        self.ir1_calibration = self._given_source(topic, firsts)
        if self.ir1_calibration == "given":
            return self._calibration.ir1, ""
        return self._calibration.ir1, self._deserialize(firsts[topic][1], self.topics[topic].msgtype,
                                                        topic).header.frame_id

    @staticmethod
    def _given_source(topic: str | None, firsts) -> str:
        return "given, replacing the bag's" if topic is not None and topic in firsts else "given"

    def _read_rig(self, firsts: dict[str, tuple[int, bytes]]) -> Rig:
        """The rig; a given colour camera (with its extrinsic) is set after the bag's extrinsics, which skip it."""
        streams = self._streams()
        ir1, ir1_frame = self._ir1(firsts)
        given_color = "color" in streams and self._calibration is not None and self._calibration.color is not None
        cameras: dict[str, tuple[Camera, str]] = {}
        for role in ("color", "ir2"):
            if role not in streams or (role == "color" and given_color):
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
        if given_color:
            rig.color, rig.T_ir1_color = self._calibration.color, self._calibration.T_ir1_color
            self.color_calibration = self._given_source(streams["color"].camera_info, firsts)
        rig.depth_scale = self._depth_scale(firsts)
        return rig

    def _transform_from(self, topic: str, firsts) -> np.ndarray:
        msg = self._deserialize(firsts[topic][1], self.topics[topic].msgtype, topic)
        return transform_matrix(msg)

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
                setattr(rig, attr, np.linalg.inv(rs2_extrinsics_matrix(msg.rotation, msg.translation)))
                continue
            if tf_tree is None:
                tf_tree = self._read_tf_static()
            T = tf_tree.lookup(ir1_frame, frames[role])
            if T is None:
                self._warn(f"{self.path}: no extrinsics between {ir1_frame or 'IR1'} and "
                           f"{frames[role] or role}; identity assumed")
                continue
            setattr(rig, attr, T)

    def _read_tf_static(self) -> "TfTree":
        tree = TfTree()
        topic = self.layout.tf_static
        if not topic or topic not in self.topics:
            return tree
        conns = [c for c in self._reader.connections if c.topic == topic]
        for conn, _, raw in self._messages(conns):
            msg = self._deserialize(raw, conn.msgtype, topic)
            for tf in msg.transforms:
                tree.add(tf.header.frame_id, tf.child_frame_id, transform_matrix(tf.transform))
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


def transform_matrix(tf) -> np.ndarray:
    """geometry_msgs/Transform → 4×4."""
    T = np.eye(4)
    q = tf.rotation
    T[:3, :3] = quaternion_to_rotation(np.array([q.x, q.y, q.z, q.w]))[0]
    T[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
    return T


def rs2_extrinsics_matrix(rotation, translation) -> np.ndarray:
    """rs2_extrinsics (column-major rotation, p_to = R p_from + t) → 4×4 T_to_from."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3).T
    T[:3, 3] = np.asarray(translation, dtype=np.float64)
    return T


class TfTree:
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
