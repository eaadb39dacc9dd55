"""Tracking, mapping, place recognition, the GTSAM back end, evaluation and the `slam` command line."""
