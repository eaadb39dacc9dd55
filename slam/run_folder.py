"""Where a `slam run` writes, so that two runs never mix their outputs.

The default folder is named after the bag's folder and name, the frontend and the mode: simulated bags are all called
seq.bag, and a monocular run must not replace an RGB-D run's results. A folder holding another run's outputs is
refused before the run unless forced (`check`); once the run has written its outputs, `record` removes what the
earlier run left beside them and writes run.json (which run the folder holds). A run that fails on the way leaves
the earlier run's outputs and run.json as they were.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from datasets.atomic import atomic_write_text
from datasets.errors import InputError

RUN_FILE = "run.json"
RECORDING_FILE = "recording.rrd"  # `--rrd` without a path
OUTPUT_FILES = ("trajectory.tum", "keyframes.tum", "report.json", "report.md", RECORDING_FILE)


@dataclass(frozen=True)
class RunIdentity:
    """What makes two runs the same run: the bag and every setting that changes the outputs."""

    bag: str  # resolved path
    settings: dict[str, str]

    def describe(self) -> str:
        flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in self.settings.items() if k in ("frontend", "mode"))
        return f"{self.bag} {flags}"


def default_folder(bag: Path, frontend: str, mode: str, root: Path = Path("runs")) -> Path:
    """runs/PARENT-STEM_FRONTEND_MODE (the bag's folder and name; a ROS2 bag folder is its own name)."""
    bag = bag.resolve()
    parent = bag.parent.name
    name = f"{parent}-{bag.stem}" if parent else bag.stem
    return root / f"{name}_{frontend}_{mode}"


def _held_identity(folder: Path) -> RunIdentity | None:
    try:
        data = json.loads((folder / RUN_FILE).read_text())
        return RunIdentity(str(data["bag"]), {str(k): str(v) for k, v in data["settings"].items()})
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def check(folder: Path, identity: RunIdentity, force: bool) -> None:
    """InputError if `folder` holds another run's outputs (or outputs of unknown origin) and not `force`."""
    if not any((folder / name).exists() for name in OUTPUT_FILES) or force:
        return
    held = _held_identity(folder)
    if held != identity:
        what = f"the run of {held.describe()}" if held else "outputs of another run"
        raise InputError(f"{folder}: holds {what}; refusing to replace them (give another --out, or --force)")


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Each output's (inode, mtime in ns): every output is written to a new file and renamed, so both change."""
    out = {}
    for name in OUTPUT_FILES:
        try:
            st = (folder / name).stat()
        except OSError:
            continue
        out[name] = (st.st_ino, st.st_mtime_ns)
    return out


def written_since(folder: Path, before: dict[str, tuple[int, int]]) -> list[str]:
    """The outputs in `folder` written since `before` was taken."""
    return [name for name, signature in snapshot(folder).items() if before.get(name) != signature]


def record(folder: Path, identity: RunIdentity, written: list[str]) -> None:
    """Make `folder` this run's: remove the outputs it did not write (an earlier run's) and write run.json."""
    for name in OUTPUT_FILES:
        if name not in written and (folder / name).exists():
            (folder / name).unlink()
    atomic_write_text(folder / RUN_FILE, json.dumps(asdict(identity), indent=2) + "\n")
