"""The per-point work of depth odometry, compiled: one pass over the current frame's points per Gauss-Newton step.

In numpy a step is ~70 array operations on ~5000 points, each paying its call overhead, and cost 0.75 ms; as one
loop it is a few tens of microseconds. Compiled on first use and cached beside this file (`cache=True`), so only the
first run after an install pays the compilation; `load_compiled` does that before a run's first frame.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _moved(T: np.ndarray, src: np.ndarray, i: int) -> tuple[float, float, float]:
    """Point i of src moved by the 4×4 T."""
    sx, sy, sz = src[i, 0], src[i, 1], src[i, 2]
    return (T[0, 0] * sx + T[0, 1] * sy + T[0, 2] * sz + T[0, 3], T[1, 0] * sx + T[1, 1] * sy + T[1, 2] * sz + T[1, 3],
            T[2, 0] * sx + T[2, 1] * sy + T[2, 2] * sz + T[2, 3])


@numba.njit(cache=True, nogil=True)
def _project(x: float, y: float, z: float, fx: float, fy: float, cx: float, cy: float, width: int,
             height: int) -> int:
    """Flat pixel index of a camera-frame point (nearest pixel), or -1 off the image or behind the camera."""
    if z <= 1e-3:
        return -1
    iz = 1.0 / z
    u = np.rint(fx * x * iz + cx)
    v = np.rint(fy * y * iz + cy)
    if u < 0 or u >= width or v < 0 or v >= height:
        return -1
    return int(v) * width + int(u)


@numba.njit(cache=True, nogil=True)
def normal_equations(src: np.ndarray, T: np.ndarray, K: np.ndarray, vertex: np.ndarray, normal: np.ndarray,
                     valid: np.ndarray, width: int, height: int, max_distance: float,
                     ) -> tuple[np.ndarray, np.ndarray, int, float, int]:
    """Huber-weighted Gauss-Newton system (H, g) of the point-to-plane error of src (N×3, current camera) moved by
    T into the reference camera, projectively associated with the reference's flat vertex/normal/valid maps; with
    the number of correspondences, their RMSE, and the number of points that land on a valid reference pixel at all
    (a correspondence or too far from it). The Jacobian is for the left perturbation T ← exp(δ)·T."""
    n = src.shape[0]
    residual = np.empty(n)
    jacobian = np.empty((n, 6))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    m = 0
    partnered = 0
    for i in range(n):
        x, y, z = _moved(T, src, i)
        pixel = _project(x, y, z, fx, fy, cx, cy, width, height)
        if pixel < 0 or not valid[pixel]:
            continue
        partnered += 1
        dx, dy, dz = x - vertex[pixel, 0], y - vertex[pixel, 1], z - vertex[pixel, 2]
        if dx * dx + dy * dy + dz * dz >= max_distance * max_distance:
            continue
        nx, ny, nz = normal[pixel, 0], normal[pixel, 1], normal[pixel, 2]
        residual[m] = nx * dx + ny * dy + nz * dz
        jacobian[m, 0] = y * nz - z * ny  # p × n, then n
        jacobian[m, 1] = z * nx - x * nz
        jacobian[m, 2] = x * ny - y * nx
        jacobian[m, 3], jacobian[m, 4], jacobian[m, 5] = nx, ny, nz
        m += 1
    H = np.zeros((6, 6))
    g = np.zeros(6)
    if m == 0:
        return H, g, 0, np.inf, partnered
    r = residual[:m]
    scale = 1.4826 * np.median(np.abs(r)) + 1e-4
    threshold = 1.345 * scale  # Huber at 1.345 σ of a robust (MAD) scale
    squares = 0.0
    for i in range(m):
        ri = r[i]
        weight = 1.0 if abs(ri) <= threshold else threshold / abs(ri)
        squares += ri * ri
        for a in range(6):
            wa = weight * jacobian[i, a]
            g[a] += wa * ri
            for b in range(a, 6):
                H[a, b] += wa * jacobian[i, b]
    for a in range(6):
        for b in range(a):
            H[a, b] = H[b, a]
    return H, g, m, np.sqrt(squares / m), partnered


@numba.njit(cache=True, nogil=True)
def truncated_cost(src: np.ndarray, T: np.ndarray, K: np.ndarray, vertex: np.ndarray, normal: np.ndarray,
                   valid: np.ndarray, width: int, height: int, truncation: float) -> float:
    """Truncated point-to-plane cost of src under T with projective association; a point without a partner costs
    the truncation."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    cap = truncation * truncation
    cost = 0.0
    for i in range(src.shape[0]):
        x, y, z = _moved(T, src, i)
        pixel = _project(x, y, z, fx, fy, cx, cy, width, height)
        if pixel < 0 or not valid[pixel]:
            cost += cap
            continue
        r = (normal[pixel, 0] * (x - vertex[pixel, 0]) + normal[pixel, 1] * (y - vertex[pixel, 1])
             + normal[pixel, 2] * (z - vertex[pixel, 2]))
        cost += min(r * r, cap)
    return cost


@numba.njit(cache=True, nogil=True)
def surface_smoothed(z: np.ndarray) -> np.ndarray:
    """Depth whose inverse is averaged over each pixel's 3×3 neighbours on its own surface (within 5 % of its depth,
    the pyramid's one-surface test): inverse depth is linear in the pixel on a plane, so a plane stays one. Normals of
    it, not of the noisy depth, build depth odometry's Jacobian (slam/depth_odometry.py)."""
    h, w = z.shape
    out = np.zeros_like(z)
    for v in range(h):
        for u in range(w):
            zc = z[v, u]
            if zc <= 0:
                continue
            total, count = np.float32(0.0), np.float32(0.0)  # float32 throughout, as the depth
            for dv in range(max(v - 1, 0), min(v + 2, h)):
                for du in range(max(u - 1, 0), min(u + 2, w)):
                    zn = z[dv, du]
                    if zn > 0 and abs(zn - zc) <= np.float32(0.05) * zc:
                        total += np.float32(1.0) / zn
                        count += np.float32(1.0)
            out[v, u] = count / total
    return out



def load_compiled() -> None:
    """Load (or, on the first run after an install, compile) the kernels now, so the first frame's latency is the
    tracker's and not the compiler's (~0.4 s from the cache)."""
    point, pose, K = np.zeros((1, 3)), np.eye(4), np.eye(3)
    normal_equations(point, pose, K, point, point, np.zeros(1, dtype=np.bool_), 1, 1, 0.1)
    truncated_cost(point, pose, K, point, point, np.zeros(1, dtype=np.bool_), 1, 1, 0.1)
    surface_smoothed(np.ones((2, 2), np.float32))
