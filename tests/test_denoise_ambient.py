"""denoise.ambient: the lit/dark cue read off an IR frame, on synthetic frames of each lighting regime and sizes."""
import cv2
import pytest

from denoise.ambient import LIT_RATIO, ambient_ratio, is_lit
from denoise.synthetic import dotted_example


@pytest.mark.parametrize("size", [(240, 320), (480, 640)])
def test_a_bright_room_reads_lit_and_the_projector_alone_reads_dark(size):
    ratios = {regime: [ambient_ratio(dotted_example(*size, regime, seed)[0]) for seed in range(3)]
              for regime in ("bright", "dark")}
    assert min(ratios["bright"]) > 1.5 * LIT_RATIO and max(ratios["dark"]) < 0.2 * LIT_RATIO
    assert is_lit(dotted_example(*size, "bright", 7)[0])
    assert not is_lit(dotted_example(*size, "dark", 7)[0])


def test_the_ratio_does_not_depend_on_the_image_size():
    """The opening's disc scales with the width, so a frame and its half-size copy read alike."""
    ir, _ = dotted_example(480, 640, "low-light", 3)
    half = cv2.resize(ir, (320, 240), interpolation=cv2.INTER_AREA)
    assert ambient_ratio(half) == pytest.approx(ambient_ratio(ir), rel=0.35)
