"""The compiled ICP step against the point-to-plane system written out in numpy (Low 2004, Huber at 1.345 σ)."""
import numpy as np

from slam.geometry import se3_exp
from slam.point_to_plane import normal_equations, truncated_cost
from tests.test_depth_odometry import look_at, pyramid_at

T_A = look_at(np.array([0.0, 0.0, 1.2]), [3.0, 3.0, 0.4])  # into a corner: two walls and the floor


def associated(ref, src, T):
    """src moved by T, each point's nearest reference pixel, and whether it lands on a valid one."""
    p = src @ T[:3, :3].T + T[:3, 3]
    h, w = ref.valid.shape
    z = np.where(p[:, 2] > 1e-3, p[:, 2], np.nan)
    u, v = np.rint(ref.K[0, 0] * p[:, 0] / z + ref.K[0, 2]), np.rint(ref.K[1, 1] * p[:, 1] / z + ref.K[1, 2])
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    pixel = np.where(inside, v * w + u, 0).astype(int)
    return p, pixel, inside & ref.flat_valid[pixel]


def residuals(ref, p, pixel):
    return np.sum(ref.flat_normal[pixel] * (p - ref.flat_vertex[pixel]), axis=1)


def test_compiled_normal_equations_equal_the_numpy_system():
    step = se3_exp(np.array([0.01, -0.02, 0.0, 0.03, 0.0, 0.08]))
    ref, cur = pyramid_at(T_A, 1).levels[-1], pyramid_at(T_A @ step, 2).levels[-1]
    src = cur.sources(2)
    h, w = ref.valid.shape
    for T in (np.eye(4), step):
        p, pixel, partnered = associated(ref, src, T)
        d = p - ref.flat_vertex[pixel]
        keep = partnered & (np.sum(d * d, axis=1) < 0.05**2)
        p, pixel = p[keep], pixel[keep]
        n = ref.flat_normal[pixel]
        r = residuals(ref, p, pixel)
        J = np.hstack([np.cross(p, n), n])  # d r / d(ω, v) for T ← exp(δ)·T
        threshold = 1.345 * (1.4826 * np.median(np.abs(r)) + 1e-4)
        Jw = J * np.minimum(1.0, threshold / np.maximum(np.abs(r), 1e-12))[:, None]

        H, g, count, rmse, partners = normal_equations(src, T, ref.K, ref.flat_vertex, ref.flat_normal,
                                                       ref.flat_valid, w, h, 0.05)
        assert count == len(r) > 1000 and partners == partnered.sum() >= count
        np.testing.assert_allclose(H, Jw.T @ J, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(g, Jw.T @ r, rtol=1e-9, atol=1e-12)
        assert np.isclose(rmse, np.sqrt(np.mean(r * r)))


def test_compiled_truncated_cost_charges_the_truncation_where_a_point_has_no_partner():
    ref = pyramid_at(T_A, 1).levels[0]
    src = pyramid_at(T_A @ se3_exp(np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.05])), 2).levels[0].sources(1)
    h, w = ref.valid.shape
    T = np.eye(4)
    p, pixel, partnered = associated(ref, src, T)
    expected = np.where(partnered, np.minimum(residuals(ref, p, pixel) ** 2, 0.2**2), 0.2**2).sum()
    cost = truncated_cost(src, T, ref.K, ref.flat_vertex, ref.flat_normal, ref.flat_valid, w, h, 0.2)
    assert 0 < partnered.sum() < len(src) and np.isclose(cost, expected)
