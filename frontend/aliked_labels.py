"""Training stage `aliked-labels`: SuperPoint learns ALIKED-t16's detections on the simulator's clean targets.

Why: the joint stage's labels come from homographic adaptation of our own shapes-trained detector and are sparse
(~58 a frame), so the shipped network learnt to fire rarely (1-80 keypoints). ALIKED (Zhao et al. 2023), pretrained
on photographs, finds hundreds of repeatable keypoints on a clean target. Each training sample holds one frame twice,
as CLEAR-IR output and as its clean target, with ALIKED's keypoints on the clean one: frontend.train.pair_batch
shows one view unwarped and the other warped, so the descriptor head learns what the dark output looks like.
Frames and labels are cached in one file, so a resumed run neither denoises nor labels again.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from datasets.atomic import atomic_path
from datasets.errors import InputError
from frontend.base import Extractor
from frontend.train import LabelledImage, file_sha256

VIEWS = ("clear-ir", "clean")  # the two views of every frame, in the order they are stacked
CACHE_NAME = "aliked_labels.npz"


def read_cache(path: Path, key: dict) -> dict[str, np.ndarray] | None:
    """The arrays of a label cache written under the same key, else None (stale or absent: recompute)."""
    if not path.is_file():
        return None
    with np.load(path) as stored:
        if "key" not in stored or json.loads(str(stored["key"])) != key:
            return None
        return {k: stored[k] for k in stored.files if k != "key"}


def write_cache(path: Path, key: dict, arrays: dict[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, key=json.dumps(key), **arrays)


def stack_views(names: Sequence[str], images: Sequence[np.ndarray]) -> tuple[list[str], list[np.ndarray]]:
    """Frames named RECORDING/INDEX/VIEW (frontend.training_frames) → (RECORDING/INDEX, H×W×2 clear-ir + clean)."""
    views: dict[str, dict[str, np.ndarray]] = {}
    for name, image in zip(names, images):
        stem, view = name.rsplit("/", 1)
        views.setdefault(stem, {})[view] = image
    missing = sorted({stem.split("/")[0] for stem, v in views.items() if set(v) != set(VIEWS)})
    if missing:
        raise InputError(f"--stage aliked-labels needs simulator recordings with truth/clean; none in "
                         f"{', '.join(missing[:3])}{' …' if len(missing) > 3 else ''}")
    return list(views), [np.dstack([v[view] for view in VIEWS]) for v in views.values()]


def aliked_keypoints(extractor: Extractor, clean: Sequence[np.ndarray], progress: bool = True) -> list[np.ndarray]:
    """ALIKED's detections (N×2 float32 pixels) on each clean target: the detector labels."""
    return [extractor.extract(image).keypoints.astype(np.float32)
            for image in tqdm(clean, desc="ALIKED labels", unit="frame", disable=not progress)]


def labelled_views(recordings: Sequence[Path], every: int, scale: float, cache: Path, *, top_k: int = 1000,
                   progress: bool = True) -> tuple[list[LabelledImage], dict]:
    """Two-view frames of training recordings with ALIKED-t16's labels, from `cache` when it was made the same way."""
    from frontend.aliked import DEFAULT_VARIANT, AlikedExtractor
    from frontend.lightglue_wheel import wheel_weights
    from frontend.training_frames import recording_frames

    weights = wheel_weights("--stage aliked-labels", f"{DEFAULT_VARIANT}.pth")
    key = {"recordings": [Path(r).resolve().name for r in recordings], "every": every, "scale": scale,
           "views": list(VIEWS), "aliked": DEFAULT_VARIANT, "aliked_sha256": file_sha256(weights), "top_k": top_k}
    stored = read_cache(cache, key)
    if stored is None:
        names, images = stack_views(*recording_frames(recordings, VIEWS, every, scale, progress))
        keypoints = aliked_keypoints(AlikedExtractor(top_k=top_k), [im[..., 1] for im in images], progress)
        stored = {"names": np.array(names), "frames": np.stack(images),
                  **{f"keypoints_{i}": kp for i, kp in enumerate(keypoints)}}
        write_cache(cache, key, stored)
    frames = stored["frames"]
    labelled = [LabelledImage(frames[i], stored[f"keypoints_{i}"]) for i in range(len(frames))]
    return labelled, {**key, "frames": len(labelled),
                      "keypoints_median": float(np.median([len(s.keypoints) for s in labelled]))}
