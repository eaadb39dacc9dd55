"""bench/slam_config_run.py: typed SlamConfig overrides, and a one-line error for a bad one."""
import pytest

from bench.slam_config_run import overrides
from datasets.errors import InputError


def test_overrides_are_typed_by_the_config_field():
    assert overrides(["flow_min_parallax_deg=0.5", "ba_window=20", "loop_closure=False"]) == {
        "flow_min_parallax_deg": 0.5, "ba_window": 20, "loop_closure": False}


@pytest.mark.parametrize("pair", ["no_such_field=1", "ba_window=", "ba_window=seven"])
def test_a_bad_override_is_an_input_error(pair):
    with pytest.raises(InputError, match="slam_config_run"):
        overrides([pair])
