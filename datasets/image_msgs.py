"""sensor_msgs/Image on the wire (ROS1 and CDR), parsed and built by hand.

Why not rosbags' deserialiser: since librealsense 2.49 every Image in a realsense-viewer bag carries 4 trailing bytes
(a float32 depth unit, announced by header.frame_id == "1") and rosbags rejects the size mismatch; and a hand parser
hands the pixels back as a numpy view of the message bytes, with no copy and no Python loop per pixel.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import cv2
import numpy as np

from datasets.errors import InputError

_U32 = struct.Struct("<I")
_CDR_LE = b"\x00\x01\x00\x00"

# encoding -> (numpy dtype of one channel, channels); ROS image_encodings names, lower-case.
ENCODINGS: dict[str, tuple[str, int]] = {
    "mono8": ("u1", 1), "8uc1": ("u1", 1),
    "mono16": ("u2", 1), "16uc1": ("u2", 1),
    "rgb8": ("u1", 3), "bgr8": ("u1", 3),
    "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "yuyv": ("u1", 2), "yuv422_yuy2": ("u1", 2),
    "uyvy": ("u1", 2), "yuv422": ("u1", 2),
}


@dataclass
class ImageMsg:
    """One parsed Image: the header, the geometry, and `data` as a read-only uint8 view of the message bytes.

    depth_units: the float32 librealsense appends after the pixels (None when the message has no trailer).
    """

    stamp_ns: int
    frame_id: str
    seq: int
    height: int
    width: int
    encoding: str
    is_bigendian: bool
    step: int
    data: np.ndarray
    depth_units: float | None = None


class _Cursor:
    """Sequential reader over a message buffer; `align` is a no-op for ROS1 and CDR's alignment for ROS2."""

    def __init__(self, raw: bytes | memoryview, cdr: bool):
        self.buf = memoryview(raw)
        self.cdr = cdr
        self.little = True
        self.pos = 0
        if cdr:
            if len(self.buf) < 4:
                raise ValueError("message shorter than its CDR header")
            self.little = self.buf[1] == 1
            self.pos = 4

    def _align(self, n: int) -> None:
        if self.cdr:
            self.pos += (-(self.pos - 4)) % n

    def u8(self) -> int:
        value = self.buf[self.pos]
        self.pos += 1
        return value

    def u32(self) -> int:
        self._align(4)
        end = self.pos + 4
        if end > len(self.buf):
            raise ValueError("message ends inside a field")
        value = int.from_bytes(self.buf[self.pos:end], "little" if self.little else "big")
        self.pos = end
        return value

    def string(self) -> str:
        n = self.u32()
        end = self.pos + n
        if end > len(self.buf):
            raise ValueError("message ends inside a string")
        text = bytes(self.buf[self.pos:end])
        self.pos = end
        return (text[:-1] if self.cdr and text.endswith(b"\0") else text).decode("utf-8", "replace")

    def stamp_ns(self) -> tuple[int, int]:
        """(seq, stamp in ns) of a std_msgs/Header (ROS2 headers have no seq: 0)."""
        seq = 0 if self.cdr else self.u32()
        sec = self.u32()
        if self.cdr and sec >= 2**31:  # builtin_interfaces/Time.sec is int32 in ROS2
            sec -= 2**32
        nsec = self.u32()
        return seq, sec * 1_000_000_000 + nsec


def header_stamp_ns(raw: bytes | memoryview, cdr: bool) -> int:
    """The header stamp (ns) of any message that starts with a std_msgs/Header, without decoding the rest."""
    try:
        return _Cursor(raw, cdr).stamp_ns()[1]
    except (ValueError, IndexError) as e:
        raise InputError(f"message too short for a std_msgs/Header ({e})") from None


def parse_image(raw: bytes | memoryview, cdr: bool, topic: str) -> ImageMsg:
    """Parse a serialised sensor_msgs/Image; `data` is a view, the 4-byte librealsense trailer is read if present."""
    try:
        c = _Cursor(raw, cdr)
        seq, stamp = c.stamp_ns()
        frame_id = c.string()
        height, width = c.u32(), c.u32()
        encoding = c.string()
        is_bigendian = bool(c.u8())
        step = c.u32()
        n = c.u32()
        start = c.pos
        if start + n > len(c.buf):
            raise ValueError(f"pixel data claims {n} bytes but the message holds {len(c.buf) - start}")
    except (ValueError, IndexError) as e:
        raise InputError(f"{topic}: malformed sensor_msgs/Image ({e})") from None
    data = np.frombuffer(c.buf, dtype=np.uint8, count=n, offset=start)
    rest = len(c.buf) - (start + n)
    depth_units = None
    if rest >= 4:
        tail = bytes(c.buf[start + n:start + n + 4])
        depth_units = struct.unpack("<f" if c.little else ">f", tail)[0]
    return ImageMsg(stamp, frame_id, seq, height, width, encoding, is_bigendian, step, data, depth_units)


def image_array(msg: ImageMsg, topic: str) -> np.ndarray:
    """Pixels as numpy: H×W for mono, H×W×3 RGB for colour. mono8/mono16/rgb8 are views; other encodings convert.

    Respects `step` (row padding) and `is_bigendian`. Unknown encodings raise InputError naming topic and encoding.
    """
    enc = msg.encoding.lower()
    if enc not in ENCODINGS:
        raise InputError(f"{topic}: unsupported image encoding {msg.encoding!r} "
                         f"(supported: {', '.join(sorted(set(ENCODINGS)))})")
    kind, channels = ENCODINGS[enc]
    itemsize = 1 if kind == "u1" else 2
    row_bytes = msg.width * channels * itemsize
    if msg.step < row_bytes or msg.data.size < msg.step * msg.height:
        raise InputError(f"{topic}: image {msg.width}x{msg.height} {msg.encoding} needs step >= {row_bytes} and "
                         f"{row_bytes * msg.height} bytes, message has step {msg.step} and {msg.data.size} bytes")
    rows = msg.data[:msg.step * msg.height].reshape(msg.height, msg.step)[:, :row_bytes]
    if itemsize == 2:
        pixels = rows.view(">u2" if msg.is_bigendian else "<u2")  # rows stay contiguous along x: a view
        return pixels if pixels.dtype == np.uint16 else pixels.astype(np.uint16)
    if channels == 1:
        return rows
    if channels == 2:  # packed 4:2:2
        packed = np.ascontiguousarray(rows).reshape(msg.height, msg.width, 2)
        code = cv2.COLOR_YUV2RGB_YUY2 if enc in ("yuyv", "yuv422_yuy2") else cv2.COLOR_YUV2RGB_UYVY
        return cv2.cvtColor(packed, code)
    pixels = rows.reshape(msg.height, msg.width, channels)
    if enc == "rgb8":
        return pixels
    if enc == "bgr8":
        return np.ascontiguousarray(pixels[..., ::-1])
    if enc == "rgba8":
        return np.ascontiguousarray(pixels[..., :3])
    return np.ascontiguousarray(pixels[..., 2::-1])  # bgra8


def encoding_for(image: np.ndarray, mono8: str = "mono8", mono16: str = "16UC1") -> str:
    """The Image encoding that stores `image` unchanged (H×W uint8/uint16, H×W×3 uint8 RGB)."""
    if image.ndim == 2 and image.dtype == np.uint8:
        return mono8
    if image.ndim == 2 and image.dtype == np.uint16:
        return mono16
    if image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8:
        return "rgb8"
    raise ValueError(f"cannot store a {image.dtype} image of shape {image.shape} (want H×W uint8/uint16 or H×W×3 uint8)")


def serialize_image(image: np.ndarray, stamp_ns: int, frame_id: str, encoding: str, cdr: bool, seq: int = 0,
                    depth_units: float | None = None) -> bytes:
    """Serialise an Image (ROS1 or little-endian CDR) from a C-contiguous array; `depth_units` appends the trailer."""
    pixels = np.ascontiguousarray(image)
    if pixels.dtype.byteorder == ">":
        pixels = pixels.astype(pixels.dtype.newbyteorder("<"))
    height, width = pixels.shape[:2]
    step = pixels.strides[0]
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [] if not cdr else [_CDR_LE]
    pos = 0  # offset after the CDR encapsulation header, for alignment

    def put_u32(value: int) -> None:
        nonlocal pos
        if cdr and pos % 4:
            parts.append(b"\0" * (4 - pos % 4))
            pos += 4 - pos % 4
        parts.append(_U32.pack(value))
        pos += 4

    def put_bytes(b: bytes) -> None:
        nonlocal pos
        parts.append(b)
        pos += len(b)

    def put_string(text: str) -> None:
        b = text.encode() + (b"\0" if cdr else b"")
        put_u32(len(b))
        put_bytes(b)

    if not cdr:
        put_u32(seq)
    put_u32(sec)
    put_u32(nsec)
    put_string(frame_id)
    put_u32(height)
    put_u32(width)
    put_string(encoding)
    put_bytes(b"\0")  # is_bigendian: we always write little-endian
    put_u32(step)
    put_u32(pixels.nbytes)
    put_bytes(pixels.tobytes())
    if depth_units is not None:
        put_bytes(struct.pack("<f", depth_units))
    return b"".join(parts)
