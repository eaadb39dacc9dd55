"""Where each stream lives in a RealSense bag: the realsense-ros and librealsense topic layouts, detected or overridden.

realsense-ros (ROS1 `/camera/...`, ROS2 `/camera/camera/...`): one topic per stream with a sibling `camera_info`,
extrinsics on `<ns>/extrinsics/depth_to_color` and /tf_static. librealsense (realsense-viewer, rs-record):
`/device_0/sensor_S/<Stream>_<index>/image/data` with `.../info/camera_info`, `.../tf/0` extrinsics to the reference
stream and per-frame `.../image/metadata`. Both readers and the writer name topics through this module.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Mapping

from datasets.errors import InputError

REALSENSE_ROS = "realsense-ros"
LIBREALSENSE = "librealsense"
CUSTOM = "custom"
LAYOUTS = (REALSENSE_ROS, LIBREALSENSE)

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
GROUND_TRUTH_TOPIC = "/ground_truth/pose"
FILE_VERSION_TOPIC = "/file_version"

# realsense-ros topic names under the namespace; the first candidate present wins (newer wrappers dropped "rect").
_ROS_IR = ("infra1/image_rect_raw", "infra1/image_raw")
_ROS_IR2 = ("infra2/image_rect_raw", "infra2/image_raw")
_ROS_DEPTH = ("aligned_depth_to_infra1/image_raw", "depth/image_rect_raw", "depth/image_raw")
_ROS_COLOR = ("color/image_raw", "color/image_rect_raw")

# librealsense stream folder names (rs2_stream name + "_" + stream index).
LRS_IR, LRS_IR2, LRS_DEPTH, LRS_COLOR = "Infrared_1", "Infrared_2", "Depth_0", "Color_0"


@dataclass(frozen=True)
class StreamTopics:
    """One image stream: its image topic, and where its intrinsics, per-frame metadata and extrinsics are."""

    image: str
    camera_info: str | None = None
    metadata: str | None = None
    extrinsics: str | None = None  # librealsense `.../tf/0`: T_stream_reference (geometry_msgs/Transform)


@dataclass(frozen=True)
class Layout:
    """The topics of one recording. `name` is realsense-ros, librealsense or custom (topics given by hand)."""

    name: str
    ir: StreamTopics
    depth: StreamTopics | None = None
    color: StreamTopics | None = None
    ir2: StreamTopics | None = None
    depth_to_color: str | None = None   # realsense-ros extrinsics topics (T_color_depth, rs2 column-major)
    depth_to_ir2: str | None = None
    tf_static: str | None = None
    depth_units: str | None = None      # librealsense option topic (std_msgs/Float32, metres per unit)
    ground_truth: str | None = None
    namespace: str = ""                 # realsense-ros namespace ("/camera", "/camera/camera"); "" otherwise


def realsense_ros_layout(namespace: str, topics: Mapping[str, str] | None = None) -> Layout:
    """realsense-ros layout under `namespace`; with `topics`, keep only streams present (None: the writer's full set)."""
    ns = namespace.rstrip("/")

    def pick(candidates: tuple[str, ...], written: str) -> str | None:
        if topics is None:
            return f"{ns}/{written}"
        return next((n for n in (f"{ns}/{c}" for c in candidates) if topics.get(n) == IMAGE), None)

    def stream(image: str | None) -> StreamTopics | None:
        if image is None:
            return None
        base = image.rsplit("/", 1)[0]
        return StreamTopics(image, f"{base}/camera_info", f"{base}/metadata")

    ir = pick(_ROS_IR, "infra1/image_rect_raw")
    if ir is None:
        raise InputError(f"no realsense-ros infra1 image topic under {ns or '/'}")
    layout = Layout(
        name=REALSENSE_ROS,
        ir=stream(ir),
        depth=stream(pick(_ROS_DEPTH, "depth/image_rect_raw")),
        color=stream(pick(_ROS_COLOR, "color/image_raw")),
        ir2=stream(pick(_ROS_IR2, "infra2/image_rect_raw")),
        depth_to_color=f"{ns}/extrinsics/depth_to_color",
        depth_to_ir2=f"{ns}/extrinsics/depth_to_infra2",
        tf_static="/tf_static",
        ground_truth=GROUND_TRUTH_TOPIC,
        namespace=ns,
    )
    if layout.depth is not None and layout.depth.image.endswith("/aligned_depth_to_infra1/image_raw"):
        layout = replace(layout, depth=replace(layout.depth, camera_info=layout.ir.camera_info))
    return _only_present(layout, topics) if topics is not None else layout


def librealsense_stream(sensor: int, stream: str, device: int = 0) -> StreamTopics:
    prefix = f"/device_{device}/sensor_{sensor}/{stream}"
    return StreamTopics(f"{prefix}/image/data", f"{prefix}/info/camera_info", f"{prefix}/image/metadata",
                        f"{prefix}/tf/0")


def librealsense_layout(topics: Mapping[str, str] | None = None) -> Layout:
    """librealsense layout; with `topics`, streams are found in whichever sensor holds them (None: D4xx numbering)."""
    def find(stream: str, default_sensor: int) -> StreamTopics | None:
        if topics is None:
            return librealsense_stream(default_sensor, stream)
        pattern = re.compile(rf"^/device_(\d+)/sensor_(\d+)/{stream}/image/data$")
        for name in sorted(topics):
            m = pattern.match(name)
            if m and topics[name] == IMAGE:
                return librealsense_stream(int(m.group(2)), stream, int(m.group(1)))
        return None

    ir = find(LRS_IR, 0) or find("Infrared_0", 0)
    if ir is None:
        raise InputError("no librealsense Infrared image topic (/device_0/sensor_*/Infrared_1/image/data)")
    depth = find(LRS_DEPTH, 0)
    units_prefix = (depth or ir).image.split("/")[:3]
    layout = Layout(
        name=LIBREALSENSE,
        ir=ir,
        depth=depth,
        color=find(LRS_COLOR, 1),
        ir2=find(LRS_IR2, 0),
        depth_units="/".join(units_prefix) + "/option/Depth_Units/value",
        ground_truth=GROUND_TRUTH_TOPIC,
    )
    return _only_present(layout, topics) if topics is not None else layout


def _only_present(layout: Layout, topics: Mapping[str, str]) -> Layout:
    """Blank out the optional topics a recording lacks, so readers never ask for a topic that is not there."""
    def keep(name: str | None) -> str | None:
        return name if name is not None and name in topics else None

    def stream(s: StreamTopics | None) -> StreamTopics | None:
        if s is None:
            return None
        return StreamTopics(s.image, keep(s.camera_info), keep(s.metadata), keep(s.extrinsics))

    return replace(
        layout,
        ir=stream(layout.ir), depth=stream(layout.depth), color=stream(layout.color), ir2=stream(layout.ir2),
        depth_to_color=keep(layout.depth_to_color), depth_to_ir2=keep(layout.depth_to_ir2),
        tf_static=keep(layout.tf_static), depth_units=keep(layout.depth_units),
        ground_truth=keep(layout.ground_truth),
    )


def detect_layout(topics: Mapping[str, str]) -> Layout | None:
    """The layout of a recording from its topics (name -> message type), or None when neither layout fits."""
    if FILE_VERSION_TOPIC in topics or any(re.match(r"^/device_\d+/sensor_\d+/", t) for t in topics):
        try:
            return librealsense_layout(topics)
        except InputError:
            pass
    namespaces = sorted({m.group(1) for t, typ in topics.items() if typ == IMAGE
                         for m in [re.match(r"^(.*)/infra1/image(?:_rect)?_raw$", t)] if m})
    if namespaces:
        return realsense_ros_layout(namespaces[0], topics)
    return None


def _sibling(image_topic: str, topics: Mapping[str, str], leaf: str, msgtype: str | None) -> str | None:
    """The `leaf` topic beside an image topic (`.../camera_info`, librealsense `.../info/camera_info`)."""
    parts = image_topic.rstrip("/").split("/")
    candidates = ["/".join(parts[:-1] + [leaf])]
    if parts[-2:] == ["image", "data"]:
        stream = "/".join(parts[:-2])
        candidates.insert(0, f"{stream}/info/{leaf}" if leaf == "camera_info" else f"{stream}/image/{leaf}")
    for c in candidates:
        if c in topics and (msgtype is None or topics[c] == msgtype):
            return c
    return None


def _override(topic: str, role: str, flag: str, topics: Mapping[str, str], fallback: StreamTopics | None
              ) -> StreamTopics:
    if topic not in topics:
        images = sorted(t for t, typ in topics.items() if typ == IMAGE)
        raise InputError(f"{flag} {topic}: no such topic in the bag; image topics: {', '.join(images) or 'none'}")
    if topics[topic] != IMAGE:
        raise InputError(f"{flag} {topic}: is {topics[topic]}, not {IMAGE}")
    info = _sibling(topic, topics, "camera_info", CAMERA_INFO) or (fallback.camera_info if fallback else None)
    meta = _sibling(topic, topics, "metadata", None) or (fallback.metadata if fallback and role == "ir" else None)
    return StreamTopics(topic, info, meta, fallback.extrinsics if fallback else None)


def resolve_layout(topics: Mapping[str, str], ir_topic: str | None = None, depth_topic: str | None = None,
                   color_topic: str | None = None) -> Layout:
    """The detected layout with any topic overrides applied (the CLI's --ir-topic/--depth-topic/--color-topic).

    An overridden stream takes its camera_info from beside its own topic, else from the stream it replaces (a
    denoised IR topic shares IR1's intrinsics). Raises InputError listing the bag's topics when no IR topic is found.
    """
    detected = detect_layout(topics)
    if detected is None and ir_topic is None:
        listing = ", ".join(f"{t} ({typ})" for t, typ in sorted(topics.items())) or "none"
        raise InputError(f"no IR image topic found (neither realsense-ros nor librealsense layout; "
                         f"pass --ir-topic); topics in the bag: {listing}")
    layout = detected or Layout(name=CUSTOM, ir=StreamTopics(ir_topic or ""),
                                ground_truth=GROUND_TRUTH_TOPIC if GROUND_TRUTH_TOPIC in topics else None,
                                tf_static="/tf_static" if "/tf_static" in topics else None)
    if ir_topic is not None:
        layout = replace(layout, ir=_override(ir_topic, "ir", "--ir-topic", topics, detected and detected.ir))
    if depth_topic is not None:
        layout = replace(layout, depth=_override(depth_topic, "depth", "--depth-topic", topics, layout.depth))
    if color_topic is not None:
        layout = replace(layout, color=_override(color_topic, "color", "--color-topic", topics, layout.color))
    return layout
