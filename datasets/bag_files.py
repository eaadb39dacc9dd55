"""Is it a bag, and which kind: the checks that turn a wrong path or a damaged file into one clear line."""
from __future__ import annotations

from pathlib import Path

from datasets.errors import InputError


def bag_error(path: Path, err: Exception) -> InputError:
    text = " ".join(str(a) for a in err.args) or type(err).__name__
    return InputError(f"{path}: cannot read bag (damaged or truncated?): {text}")


def resolve_bag_path(path: Path) -> tuple[Path, str]:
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


def ros1_index_pos(path: Path) -> int | None:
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
