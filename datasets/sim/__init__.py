"""The active-IR simulator: rooms with textured, NIR-aware materials, the D455 rig, the projector's dot pattern,
and physically grounded image formation of the IR (emitter on and off), colour, depth and clean target streams.

Typical use:
    scene = make_scene("office-1")
    renderer = Renderer(scene, d455_rig(), lighting_preset("ell"), device_seed=0)
    frame = renderer.render(T_world_ir1, frame_seed=k)   # SimFrame: ir, ir_emitter_off, clean, color, depth, ...
    poses = paper_trajectory("paper-sq2", "ell", scene).trajectory   # the paper's SQ2 at ELL, 30 Hz
"""
from datasets.sim.dot_stats import DotStats, measure_dots
from datasets.sim.lighting import PRESETS, Lighting, lighting_preset
from datasets.sim.paper_sequences import PAPER_NAMES, PAPER_SEQUENCES, PaperSequence, paper_trajectory
from datasets.sim.pattern import DotPattern, make_pattern
from datasets.sim.render import Renderer, SimFrame
from datasets.sim.rig import SimRig, d455_rig, look_at
from datasets.sim.materials import Material, make_material, uniform_material
from datasets.sim.scene import Box, DriveArea, Frustum, Quad, Scene
from datasets.sim.scenes import (SCENE_NAMES, TEST_SCENES, TRAINING_SCENES, flat_wall_scene, make_scene,
                                 require_training_scene, wall_view_pose)
from datasets.sim.sensor import Exposure, SensorModel

__all__ = [
    "Box", "DotPattern", "DotStats", "DriveArea", "Exposure", "Frustum", "Lighting", "Material", "PAPER_NAMES",
    "PAPER_SEQUENCES", "PRESETS", "PaperSequence", "Quad",
    "Renderer", "SCENE_NAMES", "Scene", "SensorModel", "SimFrame", "SimRig", "TEST_SCENES", "TRAINING_SCENES",
    "d455_rig", "flat_wall_scene", "lighting_preset", "look_at", "make_material", "make_pattern", "make_scene",
    "measure_dots", "paper_trajectory", "require_training_scene", "uniform_material", "wall_view_pose",
]
