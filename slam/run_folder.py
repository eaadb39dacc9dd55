"""Where a `slam run` writes, so that two runs never mix their outputs.

The default folder is named after the bag's folder and name, the frontend and the mode: simulated bags are all called
seq.bag, and a monocular run must not replace an RGB-D run's results. A folder is claimed by writing run.json (which
run it holds) before anything else; a folder holding another run's outputs is refused unless forced, and claiming
removes the outputs of the run it replaces, so no file of an earlier run is left beside the new ones.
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


def claim(folder: Path, identity: RunIdentity, force: bool) -> None:
    """Make `folder` this run's: refuse (InputError) if it holds another run's outputs and not `force`; then remove
    the outputs of the run it held and record this run as its owner."""
    outputs = [folder / name for name in OUTPUT_FILES if (folder / name).exists()]
    held = _held_identity(folder)
    if outputs and held != identity and not force:
        what = f"the run of {held.describe()}" if held else "outputs of another run"
        raise InputError(f"{folder}: holds {what}; refusing to replace them (give another --out, or --force)")
    for path in outputs:
        path.unlink()
    atomic_write_text(folder / RUN_FILE, json.dumps(asdict(identity), indent=2) + "\n")
