"""bench.slam_lockstep: a variant names SlamConfig fields, typed like the field, changed from the frontend's config."""
import pytest

from bench.slam_lockstep import parse_variant
from slam.config import SlamConfig


def test_a_variant_changes_only_the_fields_it_names_typed_like_them():
    base = SlamConfig(flow_window=11)
    assert parse_variant("default", base) is base
    v = parse_variant("flow_window=21,optical_flow=false,flow_min_share=0.25", base)
    assert (v.flow_window, v.optical_flow, v.flow_min_share) == (21, False, 0.25)
    assert isinstance(v.flow_window, int) and v.flow_max_points == base.flow_max_points
    with pytest.raises(SystemExit, match="no field 'flow_windw'"):
        parse_variant("flow_windw=11", base)
