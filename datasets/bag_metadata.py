"""Per-frame emitter state from a recording's metadata: librealsense KeyValue messages or the ROS2 wrapper's JSON.

Parsed from the raw message bytes (both layouts' metadata types are too varied for one typestore), so a malformed
message costs a warning, not the run.
"""
from __future__ import annotations

import json
from typing import TYPE_CHECKING

from datasets import realsense_msgs as rsm
from datasets.image_msgs import header_stamp_ns

if TYPE_CHECKING:
    from datasets.bag_reader import Recording


class EmitterMetadata:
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


def emitter_mode(flags: list[bool | None]) -> str:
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
