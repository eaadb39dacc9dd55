"""Keypoint extractors (SuperPoint-style network, ORB) and descriptor matching."""
