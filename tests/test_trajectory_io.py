import numpy as np
import pytest

from datasets.errors import InputError
from datasets.trajectory import Trajectory, quaternion_to_rotation, read_tum, rotation_to_quaternion, write_tum


def random_rotations(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return quaternion_to_rotation(q)


def test_quaternion_round_trip_covers_all_branches():
    R = random_rotations(500)
    # add the awkward 180° rotations about each axis, where the trace branch fails
    R = np.concatenate([R, np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None], np.diag([-1.0, -1, 1])[None]])
    q = rotation_to_quaternion(R)
    assert np.allclose(np.linalg.norm(q, axis=1), 1)
    assert np.allclose(quaternion_to_rotation(q), R, atol=1e-9)


def test_tum_round_trip(tmp_path):
    n = 20
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = random_rotations(n, 1)
    poses[:, :3, 3] = np.random.default_rng(2).normal(size=(n, 3))
    traj = Trajectory(np.arange(n) * 0.033 + 1.5e9, poses)
    path = tmp_path / "t.tum"
    write_tum(path, traj)
    back = read_tum(path)
    assert np.allclose(back.t, traj.t, atol=1e-6)
    assert np.allclose(back.poses, traj.poses, atol=1e-8)
    assert not list(tmp_path.glob(".*tmp*")), "atomic write left a temporary file"


@pytest.mark.parametrize("content, message", [
    ("1 2 3\n", "expected 8 columns"),
    ("# only comments\n", "no poses"),
    ("1 2 3 4 5 6 7 x\n", "not a number"),
])
def test_bad_tum_files_name_the_problem(tmp_path, content, message):
    path = tmp_path / "bad.tum"
    path.write_text(content)
    with pytest.raises(InputError, match=message):
        read_tum(path)


def test_missing_tum_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_tum(tmp_path / "nope.tum")
