"""`slam eval-denoise --history`: the frames before a scored pose come from its own path, one-frame methods are
scored exactly as without them, and a depth-using method is fed them (its output and its fused samples change)."""
from __future__ import annotations

import numpy as np
import pytest

from denoise.eval_command import output_in_ir1
from denoise.eval_history import fed_output, history_indices
from denoise.eval_set import rendered_source, sim_folder_source
from denoise.registry import make_denoiser


def _frame(history: int, every: int = 6):
    source = rendered_source(["test-office"], ["ell"], 1, 0, 0.25, history, every)
    return next(source.frames), source


@pytest.fixture(scope="module")
def frames():
    return {h: _frame(h) for h in (0, 4)}


def test_history_indices_precede_the_frame_on_its_path():
    assert history_indices(30, 4, 6) == [6, 12, 18, 24]
    assert history_indices(10, 4, 6) == [4]  # near the path's start, what a recording there would have had
    assert history_indices(0, 4, 6) == []


def test_rendered_history_is_the_poses_before_on_the_same_path_with_stereo_depth(frames):
    frame, source = frames[4]
    still, _ = frames[0]
    assert still.views == [] and np.array_equal(still.ir, frame.ir)  # the scored render is the same either way
    views = frame.views
    assert 2 <= len(views) <= 5
    stamps = [v.t for v in views]
    assert np.allclose(np.diff(stamps), 6 / 30.0)  # every 6th frame of the 30 fps path, oldest first
    assert np.array_equal(views[-1].ir, frame.ir)
    # the depth a method is fed is the renderer's stereo depth (holes, noise), never the true depth of the colour warp
    assert not np.array_equal(views[-1].depth, frame.depth_mm)
    assert (views[-1].depth == 0).sum() > (frame.depth_mm == 0).sum()
    # the earlier views show the same room from other poses along the path, not copies of the scored frame
    assert all(not np.array_equal(v.ir, frame.ir) for v in views[:-1])
    assert source.clock.render_s > 0


@pytest.mark.parametrize("name", ["raw", "ir-classical"])
def test_a_one_frame_method_is_scored_the_same_with_a_history(frames, name):
    method = make_denoiser(name)
    (still, source), (fed, _) = frames[0], frames[4]
    assert np.array_equal(output_in_ir1(method, still, source.rig), output_in_ir1(method, fed, source.rig))


def test_a_depth_using_method_sees_the_history(frames):
    fusion = make_denoiser("ir-fusion")
    (still, source), (fed, _) = frames[0], frames[4]
    alone = output_in_ir1(fusion, still, source.rig)
    with_history = output_in_ir1(fusion, fed, source.rig)
    assert not np.array_equal(alone, with_history)
    fused_frames = len(fusion._history)
    samples = sum(len(v) for _, v in fusion._history)
    fed_output(fusion, fed.views[-1:], source.rig)  # the frame with its depth, nothing before it
    assert fused_frames == len(fed.views) > len(fusion._history) == 1
    assert samples > 1.5 * sum(len(v) for _, v in fusion._history)


def test_sim_folders_carry_the_recordings_own_frames_before(tmp_path):
    from slam import cli

    run = tmp_path / "run"
    assert cli.main(["sim", "--scene", "test-lab", "--seq", "fb", "--light", "ell", "--max-frames", "3",
                     "--out", str(run)]) == 0
    frames = list(sim_folder_source([run], 3, history=1).frames)
    assert [len(f.views) for f in frames] == [1, 2, 2]
    assert frames[2].views[0].t < frames[2].views[1].t and np.array_equal(frames[2].views[0].ir, frames[1].ir)
    assert all(f.views == [] for f in sim_folder_source([run], 3).frames)
