"""What a training command is given: recordings on the command line, resolved to a bag and a sequence name, with the
reserved test scenes refused. Every command that learns from data (denoisers, features, vocabularies) goes through here.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from datasets.errors import InputError
from datasets.sim.scenes import require_training_scene

SCENE_META = "meta.json"


@dataclass
class TrainingInput:
    """One recording named on the command line: the path to open, the sequence's name, its simulator metadata."""

    recording: Path
    name: str
    meta: dict | None


def resolve_input(path: Path) -> TrainingInput:
    """A bag, a ROS2 folder, or a simulator output folder (meta.json beside seq.bag; named after the folder, since
    every simulator bag is called seq)."""
    if not path.exists():
        raise InputError(f"{path}: recording not found")
    meta_path = path / SCENE_META if path.is_dir() else path.parent / SCENE_META
    if not meta_path.is_file():
        return TrainingInput(path, path.stem if path.is_file() else path.name, None)
    try:
        meta = json.loads(meta_path.read_text())
        if not isinstance(meta, dict):
            raise ValueError
    except (ValueError, UnicodeDecodeError):
        raise InputError(f"{meta_path}: not a JSON object") from None
    folder = meta_path.parent
    recording = folder / meta["bag"] if path.is_dir() and isinstance(meta.get("bag"), str) else path
    return TrainingInput(recording, folder.name, meta)


def check_training_scene(item: TrainingInput) -> None:
    """Refuse recordings of reserved test scenes (and unknown simulator scenes), named in a simulator output's
    meta.json; a real recording has no meta.json and passes."""
    scene = (item.meta or {}).get("scene")
    if scene is None:
        return
    require_training_scene(scene)
