"""Keyframe database: bag-of-words vectors of every keyframe, scored against a query with DBoW2's L1 score.

For L1-normalised non-negative vectors, s(a, b) = 1 − ½‖a − b‖₁ = Σ min(a_w, b_w) (Gálvez-López & Tardós 2012), so
one vectorised minimum over a dense keyframe × word matrix scores the whole database.
"""
from __future__ import annotations

import numpy as np

from slam.vocabulary import Vocabulary


class KeyframeDatabase:
    def __init__(self, vocabulary: Vocabulary):
        self.vocabulary = vocabulary
        self._vectors = np.zeros((0, vocabulary.k), np.float32)
        self._ids = np.zeros(0, np.int64)

    def __len__(self) -> int:
        return len(self._ids)

    def add(self, kf_id: int, bow: np.ndarray) -> None:
        self._vectors = np.vstack([self._vectors, bow[None].astype(np.float32)])
        self._ids = np.append(self._ids, kf_id)

    def remove(self, kf_id: int) -> None:
        """Forget a culled keyframe: it is never proposed again."""
        keep = self._ids != kf_id
        self._vectors, self._ids = self._vectors[keep], self._ids[keep]

    def vector(self, kf_id: int) -> np.ndarray:
        return self._vectors[np.searchsorted(self._ids, kf_id)]

    @staticmethod
    def score(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """L1 score of a against one vector or each row of a matrix b (0 unrelated … 1 identical)."""
        return np.minimum(a, b).sum(axis=-1)

    def query(self, bow: np.ndarray, exclude: np.ndarray | None = None, min_score: float = 0.0,
              top: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Keyframe ids and scores above min_score, best first, leaving out `exclude`."""
        scores = self.score(bow, self._vectors)
        keep = scores >= min_score
        if exclude is not None and len(exclude):
            keep &= ~np.isin(self._ids, exclude)
        ids, scores = self._ids[keep], scores[keep]
        order = np.argsort(-scores, kind="stable")[:top]
        return ids[order], scores[order]
