"""make_extractor: pick an extractor by name, so configs and CLI flags name methods rather than import classes."""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from datasets.errors import InputError
from frontend.base import Extractor

# name -> "module:class"; imported on demand so ORB needs no torch and a missing optional package hurts no one else.
EXTRACTORS: dict[str, str] = {
    "superpoint": "frontend.superpoint:SuperPointExtractor",
    "orb": "frontend.orb:OrbExtractor",
    "xfeat": "frontend.xfeat:XFeatExtractor",
    "aliked": "frontend.aliked:AlikedExtractor",
    "disk": "frontend.disk:DiskExtractor",
}


def make_extractor(name: str, weights: str | Path | None = None, **options: Any) -> Extractor:
    """An extractor by registry name; `options` are those of its Options dataclass (top_k, nms_radius, ...)."""
    if name not in EXTRACTORS:
        raise InputError(f"unknown extractor {name!r}; choose one of {', '.join(EXTRACTORS)}")
    module_name, class_name = EXTRACTORS[name].split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(weights=weights, **options)
