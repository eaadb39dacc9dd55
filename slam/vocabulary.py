"""A flat bag-of-words vocabulary over the learned descriptors: k-means words with tf-idf weights.

Binary descriptors (ORB) are clustered as ±1/√bits vectors, where squared L2 distance is 4·Hamming/bits, so one
spherical k-means serves both kinds. Images become L1-normalised tf-idf histograms (Sivic & Zisserman 2003; scored
with DBoW2's L1 score, Gálvez-López & Tardós 2012). Saved as .npz with a sha256 sidecar that `load` checks.
"""
from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from datasets.atomic import atomic_write_bytes, atomic_write_text
from datasets.errors import InputError
from slam.matcher import as_signed_unit

FORMAT_VERSION = 1


@dataclass
class Vocabulary:
    """k unit-norm word centres (in the ±1/√bits space for binary descriptors) and their idf weights."""

    centroids: np.ndarray
    idf: np.ndarray
    binary: bool
    descriptor_dim: int

    @property
    def k(self) -> int:
        return len(self.centroids)

    def words(self, descriptors: np.ndarray) -> np.ndarray:
        """Nearest word of each descriptor (largest cosine; all vectors have unit norm)."""
        self._check(descriptors)
        if len(descriptors) == 0:
            return np.zeros(0, np.int64)
        return np.argmax(as_signed_unit(descriptors) @ self.centroids.T, axis=1)

    def bow(self, descriptors: np.ndarray) -> np.ndarray:
        """Dense L1-normalised tf-idf vector (length k) of one image's descriptors."""
        v = np.bincount(self.words(descriptors), minlength=self.k).astype(np.float32) * self.idf
        total = v.sum()
        return v / total if total > 0 else v

    def _check(self, descriptors: np.ndarray) -> None:
        binary = descriptors.dtype == np.uint8
        if binary != self.binary or descriptors.shape[1] != self.descriptor_dim:
            kind = "binary" if self.binary else "float"
            raise InputError(f"vocabulary expects {kind} descriptors of dim {self.descriptor_dim}, got "
                             f"{descriptors.dtype} × {descriptors.shape[1]}")

    def save(self, path: str | Path) -> None:
        """Write PATH (.npz) and PATH.sha256 atomically."""
        path = Path(path)
        buf = io.BytesIO()
        np.savez(buf, centroids=self.centroids, idf=self.idf, binary=np.array(self.binary),
                 descriptor_dim=np.array(self.descriptor_dim), version=np.array(FORMAT_VERSION))
        data = buf.getvalue()
        atomic_write_bytes(path, data)
        atomic_write_text(_sidecar(path), f"{hashlib.sha256(data).hexdigest()}  {path.name}\n")

    @staticmethod
    def load(path: str | Path) -> Vocabulary:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: vocabulary file not found")
        sidecar = _sidecar(path)
        if not sidecar.is_file():
            raise InputError(f"{path}: no checksum file {sidecar.name} beside the vocabulary")
        data = path.read_bytes()
        expected = sidecar.read_text().split()[0] if sidecar.read_text().split() else ""
        if hashlib.sha256(data).hexdigest() != expected:
            raise InputError(f"{path}: sha256 does not match {sidecar.name} (corrupt or replaced file)")
        try:
            z = np.load(io.BytesIO(data), allow_pickle=False)
            version = int(z["version"])
            centroids, idf = z["centroids"].astype(np.float32), z["idf"].astype(np.float32)
            binary, dim = bool(z["binary"]), int(z["descriptor_dim"])
        except (KeyError, ValueError, OSError) as e:
            raise InputError(f"{path}: not a vocabulary file ({e})") from None
        if version != FORMAT_VERSION or centroids.ndim != 2 or idf.shape != (len(centroids),):
            raise InputError(f"{path}: unsupported vocabulary format (version {version})")
        return Vocabulary(centroids, idf, binary, dim)


def _sidecar(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _kmeans_pp(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding (Arthur & Vassilvitskii 2007): of 2 + ln k squared-distance samples per step, keep
    the one that lowers the total potential most (plain k-means++ often seeds two centres in one tight cluster)."""
    trials = 2 + int(np.log(k))
    centres = np.empty((k, X.shape[1]), np.float32)
    centres[0] = X[rng.integers(len(X))]
    d2 = np.maximum(2 - 2 * X @ centres[0], 0)
    for i in range(1, k):
        total = d2.sum()
        cand = rng.choice(len(X), trials, p=d2 / total) if total > 0 else rng.integers(len(X), size=trials)
        d2_cand = np.minimum(d2[None], np.maximum(2 - 2 * X[cand] @ X.T, 0))
        best = int(np.argmin(d2_cand.sum(axis=1)))
        centres[i] = X[cand[best]]
        d2 = d2_cand[best]
    return centres


def build_vocabulary(descriptor_sets: Sequence[np.ndarray], k: int, seed: int, iterations: int = 20,
                     max_samples: int = 100_000, progress: bool = False) -> Vocabulary:
    """Spherical k-means over the descriptors of many images (one array per image); idf from those images."""
    sets = [d for d in descriptor_sets if len(d)]
    if not sets:
        raise InputError("build_vocabulary: no descriptors given")
    binary = sets[0].dtype == np.uint8
    dim = sets[0].shape[1]
    if any((d.dtype == np.uint8) != binary or d.shape[1] != dim for d in sets):
        raise InputError("build_vocabulary: descriptor sets differ in type or dimension")
    rng = np.random.default_rng(seed)
    X = as_signed_unit(np.concatenate(sets))
    if len(X) > max_samples:
        X = X[rng.choice(len(X), max_samples, replace=False)]
    if len(X) < k:
        raise InputError(f"build_vocabulary: {len(X)} descriptors cannot make {k} words")
    centres = _kmeans_pp(X[rng.choice(len(X), min(len(X), 20 * k), replace=False)], k, rng)
    for _ in tqdm(range(iterations), desc="vocabulary k-means", disable=not progress):
        labels = np.argmax(X @ centres.T, axis=1)
        order = np.argsort(labels, kind="stable")
        counts = np.bincount(labels, minlength=k)
        sums = np.zeros_like(centres)
        nonempty = np.flatnonzero(counts)
        sums[nonempty] = np.add.reduceat(X[order], np.r_[0, np.cumsum(counts)[:-1]][nonempty], axis=0)
        empty = counts == 0
        sums[empty] = X[rng.choice(len(X), int(empty.sum()), replace=False)]  # re-seed dead words
        new = sums / np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-12)
        if np.allclose(new, centres, atol=1e-6):
            centres = new
            break
        centres = new
    vocab = Vocabulary(centres.astype(np.float32), np.ones(k, np.float32), binary, dim)
    doc_freq = np.zeros(k)
    for d in sets:
        doc_freq[np.unique(vocab.words(d))] += 1
    vocab.idf = np.log(len(sets) / np.maximum(doc_freq, 1)).astype(np.float32)  # DBoW2's idf
    return vocab
