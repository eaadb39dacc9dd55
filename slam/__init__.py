"""Tracking, mapping, place recognition, the GTSAM back end, evaluation and the `slam` command line; `slam bench`
in slam/bench/.

Entry point: `slam.system.Slam(camera, mode, config, matcher, vocabulary).process(t, features, depth)` per frame,
then `finish()`, `trajectory()`, `keyframe_trajectory()`, `map_points()`, `loop_closures`, `stats`.
"""
