"""RealSense message types that rosbags' stock typestores lack, and the typestores we read and write bags with.

librealsense bags carry `realsense_msgs/StreamInfo`; realsense-ros bags carry `realsense2_camera/Extrinsics` (ROS1),
`realsense2_camera_msgs/msg/Extrinsics` and `.../Metadata` (ROS2) and `tf2_msgs/TFMessage` on /tf_static, which the
ROS1 Noetic store does not ship. The ROS1 definitions must hash to the md5 sums librealsense compiled in (its player
checks them), so the text below is the message definitions as the SDK and the wrappers publish them.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Literal

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

# realsense_msgs/StreamInfo as librealsense's bundled message (md5 311d7e24eac31bb87271d041bf70ff7d).
STREAM_INFO_MSG = "uint32 fps\nstring encoding\nbool is_recommended\n"

# realsense2_camera/Extrinsics (ROS1 wrapper): rotation is the rs2_extrinsics column-major 3×3.
EXTRINSICS_ROS1_MSG = "std_msgs/Header header\nfloat64[9] rotation\nfloat64[3] translation\n"
EXTRINSICS_ROS2_MSG = "float64[9] rotation\nfloat64[3] translation\n"

# realsense2_camera_msgs/msg/Metadata (ROS2 wrapper): per-frame metadata as a JSON object.
METADATA_ROS2_MSG = "std_msgs/Header header\nstring json_data\n"

TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"

STREAM_INFO = "realsense_msgs/msg/StreamInfo"
EXTRINSICS_ROS1 = "realsense2_camera/msg/Extrinsics"
EXTRINSICS_ROS2 = "realsense2_camera_msgs/msg/Extrinsics"
METADATA_ROS2 = "realsense2_camera_msgs/msg/Metadata"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

Format = Literal["ros1", "ros2"]


@lru_cache(maxsize=2)
def typestore_for(fmt: Format) -> Typestore:
    """ROS1 Noetic or ROS2 Humble typestore with the RealSense types registered (cached: building one is slow)."""
    if fmt == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        extra = {
            STREAM_INFO: STREAM_INFO_MSG,
            EXTRINSICS_ROS1: EXTRINSICS_ROS1_MSG,
            METADATA_ROS2: METADATA_ROS2_MSG,
            TF_MESSAGE: TF_MESSAGE_MSG,
        }
    elif fmt == "ros2":
        store = get_typestore(Stores.ROS2_HUMBLE)
        extra = {STREAM_INFO: STREAM_INFO_MSG, EXTRINSICS_ROS2: EXTRINSICS_ROS2_MSG, METADATA_ROS2: METADATA_ROS2_MSG}
    else:
        raise ValueError(f"unknown bag format {fmt!r}: expected 'ros1' or 'ros2'")
    types = {}
    for name, text in extra.items():
        if name not in store.types:
            types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# librealsense per-frame metadata keys (rs2_frame_metadata_value names as ros_writer stores them).
MD_FRAME_COUNTER = "Frame Counter"
MD_FRAME_TIMESTAMP = "Frame Timestamp"
MD_ACTUAL_EXPOSURE = "Actual Exposure"
MD_GAIN_LEVEL = "Gain Level"
MD_LASER_POWER = "Frame Laser Power"
MD_LASER_POWER_MODE = "Frame Laser Power Mode"
MD_EMITTER_MODE = "Frame Emitter Mode"
MD_TIMESTAMP_DOMAIN = "timestamp_domain"
MD_SYSTEM_TIME = "system_time"

# Sensor names librealsense's player recognises (ros_reader: is_depth_sensor / is_color_sensor).
STEREO_SENSOR_NAME = "Stereo Module"
COLOR_SENSOR_NAME = "RGB Camera"

# File format version realsense-viewer writes since librealsense 2.49 (recommended processing blocks topic).
LIBREALSENSE_FILE_VERSION = 4

# rs2_distortion names in librealsense camera_info <-> ROS camera_info names (as realsense-ros maps them).
_LRS_TO_ROS_DISTORTION = {
    "none": "none",
    "brown conrady": "plumb_bob",
    "modified brown conrady": "plumb_bob",
    "inverse brown conrady": "plumb_bob",
    "kannala brandt4": "equidistant",
}
_ROS_TO_LRS_DISTORTION = {"none": "None", "plumb_bob": "Brown Conrady", "equidistant": "Kannala Brandt4"}


def ros_distortion_model(name: str) -> str:
    """A camera_info distortion model in ROS naming (librealsense bags use rs2_distortion names)."""
    return _LRS_TO_ROS_DISTORTION.get(name.strip().lower(), name.strip() or "none")


def librealsense_distortion_model(name: str) -> str:
    """The rs2_distortion name librealsense's player expects for a ROS distortion model."""
    return _ROS_TO_LRS_DISTORTION.get(name.strip().lower(), "None")
