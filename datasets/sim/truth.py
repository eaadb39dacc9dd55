"""Simulator-only ground truth beside a bag: clean targets, dot masks, emitter-off frames, markers in view.

These exist for training and scoring only. They live in a folder beside the bag, never in the bag, so nothing that
reads a recording (`slam run`) can see them: a real D455 bag has no such folder.

Layout of DIR/truth/: clean/NNNNNN.png, nir/NNNNNN.png (the NIR target; absent in older renders), dots/NNNNNN.png
(0/255), ir_off/NNNNNN.png, markers.jsonl (one JSON object per frame: index, t, markers [{id, corners [[x, y] × 4]}]).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from datasets.atomic import atomic_path
from datasets.errors import InputError


@dataclass
class MarkerInView:
    """An ArUco marker (DICT_4X4_50 id) visible in IR1, corners in IR1 pixels (x, y), in cv2.aruco's order."""

    id: int
    corners: np.ndarray


@dataclass
class FrameTruth:
    index: int
    t: float
    clean: np.ndarray
    dot_mask: np.ndarray
    ir_emitter_off: np.ndarray
    markers: list[MarkerInView]
    clean_nir: np.ndarray | None = None


def _write_png(path: Path, image: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", image)
        if not ok:
            raise RuntimeError(f"could not encode {path}")
        tmp.write_bytes(buf.tobytes())


class TruthWriter:
    """Streams per-frame truth into DIR/truth/; markers.jsonl is appended and flushed per frame."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        for sub in ("clean", "nir", "dots", "ir_off"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self._markers = open(self.root / "markers.jsonl", "w")

    def write(self, truth: FrameTruth) -> None:
        name = f"{truth.index:06d}.png"
        _write_png(self.root / "clean" / name, truth.clean)
        if truth.clean_nir is not None:
            _write_png(self.root / "nir" / name, truth.clean_nir)
        _write_png(self.root / "dots" / name, truth.dot_mask.astype(np.uint8) * 255)
        _write_png(self.root / "ir_off" / name, truth.ir_emitter_off)
        record = {
            "index": truth.index,
            "t": truth.t,
            "markers": [{"id": int(m.id), "corners": np.asarray(m.corners).round(3).tolist()} for m in truth.markers],
        }
        self._markers.write(json.dumps(record) + "\n")
        self._markers.flush()

    def close(self) -> None:
        self._markers.close()

    def __enter__(self) -> "TruthWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TruthReader:
    """Random access to a simulator output's truth folder, by frame index (for training and scoring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        markers_file = self.root / "markers.jsonl"
        if not markers_file.is_file():
            raise InputError(f"{self.root}: not a simulator truth folder (no markers.jsonl)")
        self._records = {}
        for line in markers_file.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                self._records[r["index"]] = r

    @property
    def indices(self) -> list[int]:
        return sorted(self._records)

    def _read(self, sub: str, index: int) -> np.ndarray:
        path = self.root / sub / f"{index:06d}.png"
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{path}: missing or unreadable truth image")
        return image

    def clean(self, index: int, shape: tuple[int, int] | None = None) -> np.ndarray:
        """The clean target alone (H×W uint8), for a benchmark's oracle preprocessing or a training view; resized
        (INTER_AREA) to `shape` (H, W) when given, e.g. that of a resized recording."""
        return _resized(self._read("clean", index), shape)

    @property
    def has_nir(self) -> bool:
        return (self.root / "nir").is_dir() and any((self.root / "nir").iterdir())

    def nir(self, index: int, shape: tuple[int, int] | None = None) -> np.ndarray:
        """The NIR target (H×W uint8: NIR albedo under even light), resized like clean()."""
        return _resized(self._read("nir", index), shape)

    def __getitem__(self, index: int) -> FrameTruth:
        if index not in self._records:
            raise KeyError(index)
        r = self._records[index]
        return FrameTruth(
            index=index,
            t=r["t"],
            clean=self._read("clean", index),
            dot_mask=self._read("dots", index) > 127,
            ir_emitter_off=self._read("ir_off", index),
            markers=[MarkerInView(m["id"], np.array(m["corners"], dtype=np.float32)) for m in r["markers"]],
            clean_nir=self._read("nir", index) if (self.root / "nir" / f"{index:06d}.png").is_file() else None,
        )


def _resized(image: np.ndarray, shape: tuple[int, int] | None) -> np.ndarray:
    if shape is None or image.shape == tuple(shape):
        return image
    return cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
