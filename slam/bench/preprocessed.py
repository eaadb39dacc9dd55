"""The bench's preprocessed-frame cache: a frontend that runs twice on one sequence (monocular and RGB-D) denoises
it once. The first run records every output frame and its measured latency beside the rendered sequence; the later
ones replay them in order, and their reports keep the latency that was measured, not the replay's.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from datasets.atomic import atomic_path

FOLDER = "preprocessed"  # inside a rendered sequence's folder (which the cache's .gitignore already covers)


def cache_path(sequence_folder: Path, frontend: str, scale: float, weights_sha256: str | None, code: str) -> Path:
    """One file per frontend, image scale, weights and code: any of them changed makes other frames."""
    return sequence_folder / FOLDER / f"{frontend}_x{scale:g}_{(weights_sha256 or 'none')[:12]}_{code[:12]}.npz"


class CachedPreprocessing:
    """A denoiser's stand-in for one run: replays `path` when it holds the frames, else denoises and records them.

    Runs on one sequence read the same frames in the same order (the denoiser is reset per run and sees no
    mode-dependent input: a depth-fusing one is given the depth in both modes), so the k-th call gets the k-th frame.
    """

    def __init__(self, denoiser, path: Path):
        self.inner, self.path = denoiser, path
        self.name, self.uses_depth = denoiser.name, denoiser.uses_depth
        self.replaying = path.is_file()
        if self.replaying:
            with np.load(path) as stored:
                self._frames, self._ms = list(stored["frames"]), list(stored["ms"])
        else:
            self._frames, self._ms = [], []
        self._next = 0

    def reset(self) -> None:
        self.inner.reset()
        self._next = 0

    def denoise_view(self, image: np.ndarray, depth_m: np.ndarray | None = None, camera=None,
                     t: float | None = None) -> np.ndarray:
        if self.replaying:
            if self._next >= len(self._frames) or self._frames[self._next].shape != image.shape[:2]:
                raise RuntimeError(f"{self.path}: the cached frames do not match this run's (delete the file)")
            out = self._frames[self._next]
        else:
            t0 = time.perf_counter()
            out = self.inner.denoise_view(image, depth_m, camera, t)
            self._ms.append((time.perf_counter() - t0) * 1e3)
            self._frames.append(out)
        self._next += 1
        return out

    def measured_ms(self) -> list[float]:
        """The latency measured when the frames were made, one per frame this run used."""
        return self._ms[: self._next]

    def save(self) -> None:
        """Keep what a complete run denoised (not called after an interrupted run: a replay needs every frame)."""
        if self.replaying or not self._frames:
            return
        with atomic_path(self.path) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, frames=np.stack(self._frames), ms=np.array(self._ms))
