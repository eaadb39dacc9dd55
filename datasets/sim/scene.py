"""Scene description: primitives (boxes, vertical frustums, quads) and materials whose visible and NIR albedo differ.

World frame: z up, floor at z = 0, metres. Every primitive answers two questions for the ray caster: where does a ray
bundle hit me (`intersect`), and what surface is at these points (`surface`: normal, texture coordinates, face).
Direction and point arrays are component-first (3×...) so that each component is a contiguous float32 array.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

EPS_T = 1e-4  # rays start this far from their origin (metres along a unit-z ray), so a surface never hits itself
DECAL_OFFSET = 0.002  # posters and markers float this far in front of the surface they are stuck on


@dataclass(eq=False)
class Material:
    """A surface finish with a texture of visible R, G, B albedo and NIR (850 nm) albedo, all in [0, 1].

    texel_size: metres per texel for a texture tiled over the surface (on vertical faces its row 0 is at the bottom
    and rows grow upward); None for a decal whose texture spans its face (drawn the usual way up).
    gloss, shininess: Blinn-Phong specular weight and exponent (shiny surfaces reflect a sharper, brighter pattern).
    dot_spread: how much the surface widens a projected dot (fibres and translucency blur it, polish keeps it sharp).
    """

    name: str
    texture: np.ndarray
    texel_size: float | None = 0.01
    gloss: float = 0.0
    shininess: float = 10.0
    dot_spread: float = 1.0
    _atlas: np.ndarray = field(init=False, repr=False)
    _level_size: np.ndarray = field(init=False, repr=False)
    _level_x0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # A box-filtered mip pyramid keeps far, fine textures from aliasing into fake dots. The levels sit side by
        # side in one atlas, each with a one-texel border (wrapped for tiles, replicated for decals), so a single
        # cv2.remap call serves pixels that need different levels.
        levels = [np.ascontiguousarray(self.texture, dtype=np.float32)]
        while min(levels[-1].shape[:2]) >= 8:
            top = levels[-1]
            levels.append(cv2.resize(top, (top.shape[1] // 2, top.shape[0] // 2), interpolation=cv2.INTER_AREA))
        border = cv2.BORDER_WRAP if self.tiled else cv2.BORDER_REPLICATE
        padded = [cv2.copyMakeBorder(level, 1, 1, 1, 1, border) for level in levels]
        self._atlas = np.zeros((padded[0].shape[0], sum(p.shape[1] for p in padded), 4), np.float32)
        x0 = np.cumsum([0] + [p.shape[1] for p in padded[:-1]])
        for start, p in zip(x0, padded):
            self._atlas[:p.shape[0], start:start + p.shape[1]] = p
        self._level_size = np.array([lv.shape[1::-1] for lv in levels], np.float32)  # (w, h) per level
        self._level_x0 = (x0 + 1).astype(np.float32)

    @property
    def tiled(self) -> bool:
        return self.texel_size is not None

    def sample(self, uv: np.ndarray, footprint: np.ndarray, uv_per_metre: tuple[float, float]) -> np.ndarray:
        """Albedo (4×N) at surface coordinates uv (2×N, metres); footprint: one pixel's size on the surface in
        metres (N); uv_per_metre: the face's 1/width, 1/height, over which a decal stretches its texture."""
        w, h = self._level_size[0]
        if self.tiled:
            scale_u = scale_v = 1.0 / self.texel_size  # level-0 texels per metre
        else:  # a decal stretches its texture over the face
            scale_u, scale_v = w * uv_per_metre[0], h * uv_per_metre[1]
        texels_per_pixel = footprint * np.float32(max(scale_u, scale_v))
        level = np.rint(np.log2(np.maximum(texels_per_pixel, np.float32(1e-6))))
        level = np.clip(level, 0, len(self._level_size) - 1).astype(np.intp)
        size = self._level_size[level]  # N×2: each level's exact size, also for odd halvings
        x = uv[0] * (np.float32(scale_u / w) * size[:, 0]) - np.float32(0.5)
        y = uv[1] * (np.float32(scale_v / h) * size[:, 1]) - np.float32(0.5)
        if self.tiled:  # into one period; the wrapped border serves the seam
            x -= size[:, 0] * np.floor(x / size[:, 0])
            y -= size[:, 1] * np.floor(y / size[:, 1])
        else:
            x = np.clip(x, np.float32(-0.5), size[:, 0] - np.float32(0.5))
            y = np.clip(y, np.float32(-0.5), size[:, 1] - np.float32(0.5))
        return _remap(self._atlas, x + self._level_x0[level], y + np.float32(1.0))


_REMAP_ROW = 1024  # cv2.remap maps are images: lay the N lookups out in rows of this length


def _remap(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an h×w×C image at continuous texel coordinates (pixel-centre convention) → C×N."""
    n = x.shape[0]
    rows = -(-n // _REMAP_ROW)
    maps = np.zeros((2, rows * _REMAP_ROW), np.float32)
    maps[0, :n] = x
    maps[1, :n] = y
    out = cv2.remap(img, maps[0].reshape(rows, -1), maps[1].reshape(rows, -1), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(rows * _REMAP_ROW, -1)[:n].T


@dataclass(eq=False)
class SurfacePatch:
    """What a primitive reports at hit points: world normals (3×N), surface coordinates in metres (2×N, from the
    face's corner), face index (N), and 1/size of the face (for decals)."""

    normals: np.ndarray
    uv: np.ndarray
    face: np.ndarray
    uv_per_metre: tuple[float, float] = (1.0, 1.0)


def _rotz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(eq=False)
class Box:
    """An oriented box (yaw about z). materials: one for all faces or six for (−x, +x, −y, +y, −z, +z) in the box's
    own frame. inward=True makes it a room shell seen from inside (rays hit its far side)."""

    centre: np.ndarray
    half: np.ndarray
    materials: tuple[Material, ...]
    yaw: float = 0.0
    inward: bool = False

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, np.float64)
        self.half = np.asarray(self.half, np.float64)
        self._R = _rotz(self.yaw)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * self.half
        world = corners @ self._R.T + self.centre
        self.aabb = (world.min(0), world.max(0))

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        p = origin - self.centre
        if self.yaw == 0.0:
            o, d = p, dirs
        else:
            c, s = self._R[0, 0], self._R[1, 0]
            o = (c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2])
            d = (c * dirs[0] + s * dirs[1], -s * dirs[0] + c * dirs[1], dirs[2])
        t_near = np.full(dirs.shape[1:], -np.inf, np.float32)
        t_far = np.full(dirs.shape[1:], np.inf, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            for axis in range(3):
                inv = np.float32(1.0) / d[axis]
                t1 = (np.float32(-self.half[axis] - o[axis])) * inv
                t2 = (np.float32(self.half[axis] - o[axis])) * inv
                np.fmax(t_near, np.fmin(t1, t2), out=t_near)
                np.fmin(t_far, np.fmax(t1, t2), out=t_far)
        if self.inward:
            return np.where(t_far > EPS_T, t_far, np.float32(np.inf))
        hit = (t_near <= t_far) & (t_far > EPS_T)
        return np.where(hit, np.where(t_near > EPS_T, t_near, t_far), np.float32(np.inf))

    def surface(self, points: np.ndarray) -> SurfacePatch:
        rel = points - self.centre.astype(np.float32)[:, None]
        local = rel if self.yaw == 0.0 else rotate_z(self._R.T, rel)
        half = self.half.astype(np.float32)
        r0, r1, r2 = (np.abs(local[k]) * np.float32(1 / half[k]) for k in range(3))
        on_x = (r0 >= r1) & (r0 >= r2)
        on_y = ~on_x & (r1 >= r2)
        on_z = ~(on_x | on_y)
        axis = on_y.astype(np.intp) + 2 * on_z
        coord = np.where(on_x, local[0], np.where(on_y, local[1], local[2]))
        positive = coord > 0
        face = axis * 2 + positive
        sign = np.where(positive, np.float32(1), np.float32(-1))
        normals = np.stack([on_x * sign, on_y * sign, on_z * sign])
        if self.yaw != 0.0:
            normals = rotate_z(self._R, normals)
        shifted = local + half[:, None]  # metres from the box's minimum corner
        # Vertical faces: (left to right as seen from the side that shows, height above the bottom), so prints
        # read the right way round; horizontal faces: (x, y).
        u = np.where(on_x, shifted[1], shifted[0])
        mirrored = (on_x & ~positive) | (on_y & positive)
        if self.inward:
            mirrored = (on_x | on_y) & ~mirrored
        u = np.where(mirrored, np.where(on_x, 2 * half[1], 2 * half[0]) - u, u)
        v = np.where(on_z, shifted[1], shifted[2])
        return SurfacePatch(normals, np.stack([u, v]), face)


def rotate_z(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Apply a rotation about z (3×3) to component-first float32 vectors (3×N)."""
    c, s = np.float32(R[0, 0]), np.float32(R[1, 0])
    return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


@dataclass(eq=False)
class Frustum:
    """A vertical truncated cone (a cylinder when both radii match, a cone when the top radius is 0).

    materials: one for all or (side, bottom, top).
    """

    centre: np.ndarray
    half_height: float
    radius_bottom: float
    radius_top: float
    materials: tuple[Material, ...]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, np.float64)
        r = max(self.radius_bottom, self.radius_top)
        ext = np.array([r, r, self.half_height])
        self.aabb = (self.centre - ext, self.centre + ext)
        # radius(z) = A + B z in the local frame, z in [−h, h]
        self._A = 0.5 * (self.radius_bottom + self.radius_top)
        self._B = (self.radius_top - self.radius_bottom) / (2 * self.half_height)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        ox, oy, oz = (origin - self.centre).astype(np.float32)
        dx, dy, dz = dirs[0], dirs[1], dirs[2]
        A, B, h = np.float32(self._A), np.float32(self._B), np.float32(self.half_height)
        ro = A + B * oz
        a = dx * dx + dy * dy - (B * B) * dz * dz
        b = ox * dx + oy * dy - (B * ro) * dz
        c = ox * ox + oy * oy - ro * ro
        disc = b * b - a * c
        best = np.full(dirs.shape[1:], np.inf, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.maximum(disc, 0))
            for root in ((-b - sq) / a, (-b + sq) / a):
                z = oz + root * dz
                ok = (disc >= 0) & (root > EPS_T) & (np.abs(z) <= h) & (A + B * z >= 0) & (root < best)
                np.copyto(best, root, where=ok)
            for zc, rc in ((-h, self.radius_bottom), (h, self.radius_top)):
                if rc <= 0:
                    continue
                tc = (zc - oz) / dz
                x = ox + tc * dx
                y = oy + tc * dy
                ok = (tc > EPS_T) & (x * x + y * y <= np.float32(rc * rc)) & (tc < best)
                np.copyto(best, tc, where=ok)
        return best

    def surface(self, points: np.ndarray) -> SurfacePatch:
        p = points - self.centre.astype(np.float32)[:, None]
        h = np.float32(self.half_height)
        rho = np.sqrt(p[0] * p[0] + p[1] * p[1])
        radius = np.float32(self._A) + np.float32(self._B) * p[2]
        dist = np.stack([np.abs(rho - radius), np.abs(p[2] + h), np.abs(p[2] - h)])
        face = np.argmin(dist, axis=0)
        side = np.stack([p[0], p[1], np.float32(-self._B) * radius])
        side /= np.maximum(np.sqrt((side * side).sum(0)), np.float32(1e-9))
        cap = np.where(face == 1, np.float32(-1), np.float32(1))
        on_side = face == 0
        zero = np.float32(0)
        normals = np.stack([np.where(on_side, side[0], zero), np.where(on_side, side[1], zero),
                            np.where(on_side, side[2], cap)])
        angle = np.mod(np.arctan2(p[1], p[0]) - np.float32(self.yaw), np.float32(2 * np.pi))
        r = np.float32(max(self.radius_bottom, self.radius_top))
        u = np.where(on_side, angle * np.float32(max(self._A, 1e-3)), p[0] + r)
        v = np.where(on_side, p[2] + h, p[1] + r)
        return SurfacePatch(normals, np.stack([u, v]), face)


@dataclass(eq=False)
class Quad:
    """A flat rectangle (wall, poster, marker, whiteboard). u_axis runs along the texture's rows (left → right),
    v_axis down its columns; the front normal v × u faces a viewer who sees the texture upright."""

    centre: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    width: float
    height: float
    material: Material

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, np.float64)
        self.u_axis = np.asarray(self.u_axis, np.float64) / np.linalg.norm(self.u_axis)
        self.v_axis = np.asarray(self.v_axis, np.float64) / np.linalg.norm(self.v_axis)
        self.normal = np.cross(self.v_axis, self.u_axis)
        self.materials = (self.material,)
        corners = self.corners()
        self.aabb = (corners.min(0) - 1e-4, corners.max(0) + 1e-4)

    def corners(self) -> np.ndarray:
        """4×3 world corners: top-left, top-right, bottom-right, bottom-left of the texture (cv2.aruco order)."""
        hu, hv = 0.5 * self.width * self.u_axis, 0.5 * self.height * self.v_axis
        return np.stack([self.centre - hu - hv, self.centre + hu - hv, self.centre + hu + hv, self.centre - hu + hv])

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        rel = origin - self.centre
        n, u, v = (a.astype(np.float32) for a in (self.normal, self.u_axis, self.v_axis))
        dn = n[0] * dirs[0] + n[1] * dirs[1] + n[2] * dirs[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.float32(-rel @ self.normal) / dn
            a = np.float32(rel @ self.u_axis) + t * (u[0] * dirs[0] + u[1] * dirs[1] + u[2] * dirs[2])
            b = np.float32(rel @ self.v_axis) + t * (v[0] * dirs[0] + v[1] * dirs[1] + v[2] * dirs[2])
            hit = (t > EPS_T) & (np.abs(a) <= 0.5 * self.width) & (np.abs(b) <= 0.5 * self.height)
        return np.where(hit, t, np.float32(np.inf))

    def surface(self, points: np.ndarray) -> SurfacePatch:
        rel = points - self.centre.astype(np.float32)[:, None]
        u, v = self.u_axis.astype(np.float32), self.v_axis.astype(np.float32)
        uv = np.stack([u @ rel + np.float32(0.5 * self.width), v @ rel + np.float32(0.5 * self.height)])
        normals = np.repeat(self.normal.astype(np.float32)[:, None], points.shape[1], axis=1)
        return SurfacePatch(normals, uv, np.zeros(points.shape[1], np.intp), (1.0 / self.width, 1.0 / self.height))


Primitive = Box | Frustum | Quad


@dataclass(frozen=True)
class DriveArea:
    """A free square (seen from above) in which a ground robot can drive laps: centre xy and half its side."""

    centre: np.ndarray
    half_side: float


@dataclass(eq=False)
class MarkerPlacement:
    """An ArUco marker in the scene: id, the 4×3 world corners of its black square (cv2.aruco order), its quad."""

    marker_id: int
    corners: np.ndarray
    primitive: int


@dataclass(eq=False)
class Scene:
    """Primitives plus the room lights; the scene library fills in drive_area and fb_target for trajectories."""

    primitives: list[Primitive]
    lights: np.ndarray = field(default_factory=lambda: np.array([[0.0, 0.0, 3.0]]))
    name: str = "custom"
    drive_area: DriveArea | None = None
    fb_target: np.ndarray | None = None
    markers: list[MarkerPlacement] = field(default_factory=list)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min xyz, max xyz): the room shell's box if there is one, else the union of all primitives."""
        shells = [p for p in self.primitives if isinstance(p, Box) and p.inward]
        boxes = [p.aabb for p in (shells or self.primitives)]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def add_decal(self, material: Material, centre, normal, width: float, height: float) -> int:
        """Stick a quad with `material` on a vertical surface with outward `normal`; returns its primitive index."""
        normal = np.asarray(normal, np.float64) / np.linalg.norm(normal)
        u = np.cross(-normal, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        centre = np.asarray(centre, np.float64) + DECAL_OFFSET * normal
        self.primitives.append(Quad(centre, u, [0.0, 0.0, -1.0], width, height, material))
        return len(self.primitives) - 1

    def add_marker(self, marker_id: int, centre, normal, side: float) -> MarkerPlacement:
        """Stick an ArUco DICT_4X4_50 marker (black square of `side` metres plus its white quiet zone) on a wall."""
        material = aruco_material(marker_id)
        total = side * ARUCO_TOTAL_MODULES / ARUCO_MARKER_MODULES
        index = self.add_decal(material, centre, normal, total, total)
        quad = self.primitives[index]
        hu, hv = 0.5 * side * quad.u_axis, 0.5 * side * quad.v_axis
        c = quad.centre
        corners = np.stack([c - hu - hv, c + hu - hv, c + hu + hv, c - hu + hv])
        placement = MarkerPlacement(marker_id, corners, index)
        self.markers.append(placement)
        return placement


# ---------------------------------------------------------------------------------------------------------------
# Materials. Spectral facts behind the NIR albedos: carbon black (toner, black plastic, rubber) absorbs at 850 nm;
# most dyes and organic pigments are transparent there, so dyed paper, fabric and paint look like their (bright)
# substrate; wood, cardboard and foliage are brighter in NIR than in visible light.
# ---------------------------------------------------------------------------------------------------------------

ARUCO_MARKER_MODULES = 6  # 4×4 data bits plus a one-module black border
ARUCO_TOTAL_MODULES = 8  # plus a one-module white quiet zone on each side
_PX_PER_MODULE = 16
_ARUCO_DICT = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)


def periodic_noise(rng: np.random.Generator, h: int, w: int, sigma_px: float | tuple[float, float]) -> np.ndarray:
    """Unit-variance Gaussian-filtered noise that tiles seamlessly (filtered in the Fourier domain);
    sigma_px is one blur width or (rows, columns) for streaks."""
    sy, sx = (sigma_px, sigma_px) if np.isscalar(sigma_px) else sigma_px
    white = rng.standard_normal((h, w))
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    spectrum = np.fft.rfft2(white) * np.exp(-2 * np.pi**2 * ((sx * fx) ** 2 + (sy * fy) ** 2))
    field_ = np.fft.irfft2(spectrum, s=(h, w))
    return (field_ / max(field_.std(), 1e-12)).astype(np.float32)


def _texture(vis: np.ndarray, nir: np.ndarray) -> np.ndarray:
    return np.clip(np.dstack([vis, nir[..., None]]), 0.0, 1.0).astype(np.float32)


def _mottle(rng, h, w, amps: dict[float, float]) -> np.ndarray:
    """1 + Σ amplitude · noise(σ): multiplicative albedo variation at several scales."""
    out = np.ones((h, w), np.float32)
    for sigma, amp in amps.items():
        out += amp * periodic_noise(rng, h, w, sigma)
    return out


def _text_mask(shape: tuple[int, int], text: str, org: tuple[int, int], scale: float, thickness: int) -> np.ndarray:
    """Where `text` would be printed (cv2 only draws text into 8-bit images)."""
    canvas = np.zeros(shape, np.uint8)
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, 255, thickness)
    return canvas > 127


def _grey(rgb) -> float:
    return float(0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2])


def painted_wall(rng: np.random.Generator) -> Material:
    """Eggshell paint, mottled by the roller, with a skirting board, sockets and scuffs (rows: height above floor)."""
    h, w = 512, 512
    base = np.array(rng.choice([[0.86, 0.85, 0.80], [0.78, 0.80, 0.82], [0.80, 0.74, 0.62], [0.70, 0.78, 0.84],
                                [0.74, 0.82, 0.72], [0.88, 0.84, 0.66], [0.66, 0.66, 0.68]]))
    base = base * rng.uniform(0.92, 1.05)
    mottle = _mottle(rng, h, w, {60.0: 0.04, 8.0: 0.025, 1.2: 0.03})
    vis = base[None, None, :] * mottle[..., None]
    nir = (0.55 + 0.35 * _grey(base)) * mottle
    skirt = int(rng.integers(8, 15))
    skirt_rgb = np.array(rng.choice([[0.15, 0.12, 0.10], [0.45, 0.32, 0.20], [0.85, 0.85, 0.85]]))
    vis[:skirt] = skirt_rgb * _mottle(rng, skirt, w, {3.0: 0.05})[..., None]
    nir[:skirt] = 0.25 + 0.6 * _grey(skirt_rgb)
    for _ in range(int(rng.integers(4, 9))):  # sockets and switches: white plastic plates with dark holes
        x, y = int(rng.integers(0, w - 12)), int(rng.choice([30, 110]))
        vis[y:y + 8, x:x + 12] = 0.92
        nir[y:y + 8, x:x + 12] = 0.88
        vis[y + 3:y + 5, x + 3:x + 5] = 0.05
        nir[y + 3:y + 5, x + 3:x + 5] = 0.05
    for _ in range(int(rng.integers(10, 25))):  # scuffs (rubber: dark in both bands)
        x, y = int(rng.integers(0, w)), int(rng.integers(skirt, 90))
        cv2.ellipse(vis, (x, y), (int(rng.integers(2, 8)), 1), float(rng.uniform(0, 180)), 0, 360,
                    (base * 0.7).tolist(), -1)
        cv2.ellipse(nir, (x, y), (int(rng.integers(2, 8)), 1), float(rng.uniform(0, 180)), 0, 360,
                    float(nir.mean() * 0.8), -1)
    return Material("painted-wall", _texture(vis, nir), 0.01, gloss=0.0, dot_spread=1.0)


def carpet(rng: np.random.Generator) -> Material:
    """Loop-pile carpet: strong texel-scale noise and flecks; nylon dyes keep it fairly bright in NIR."""
    h = w = 256
    base = np.array(rng.choice([[0.22, 0.24, 0.28], [0.30, 0.26, 0.22], [0.18, 0.22, 0.30], [0.34, 0.34, 0.32]]))
    tone = _mottle(rng, h, w, {0.6: 0.12, 3.0: 0.08, 25.0: 0.06})
    fleck = rng.random((h, w)) < 0.015
    tone[fleck] *= rng.uniform(0.6, 1.4, int(fleck.sum()))
    vis = base[None, None, :] * tone[..., None]
    nir = rng.uniform(0.38, 0.52) * tone
    return Material("carpet", _texture(vis, nir), 0.004, gloss=0.0, dot_spread=1.35)


def concrete(rng: np.random.Generator) -> Material:
    """Sealed concrete floor with stains and an expansion joint at the tile edge."""
    h = w = 512
    tone = _mottle(rng, h, w, {40.0: 0.08, 4.0: 0.05, 0.7: 0.05})
    stains = np.clip(periodic_noise(rng, h, w, 15.0) - 1.2, 0, None)
    tone -= 0.25 * stains
    tone[:3] *= 0.45
    tone[:, :3] *= 0.45
    grey = rng.uniform(0.38, 0.50)
    vis = np.dstack([tone * grey * 1.02, tone * grey, tone * grey * 0.96])
    return Material("concrete", _texture(vis, tone * grey * 0.92), 0.005, gloss=0.08, shininess=12, dot_spread=1.05)


def ceiling_tiles(rng: np.random.Generator) -> Material:
    """Fissured acoustic tiles on a 0.6 m T-bar grid."""
    h = w = 480
    tone = _mottle(rng, h, w, {0.8: 0.06, 6.0: 0.03})
    tone[rng.random((h, w)) < 0.02] *= 0.6
    grid = np.zeros((h, w), bool)
    for k in range(0, h, 60):
        grid[k:k + 2] = True
        grid[:, k:k + 2] = True
    tone[grid] = 0.8
    vis = np.dstack([tone * 0.85] * 3)
    return Material("ceiling-tiles", _texture(vis, tone * 0.82), 0.01, gloss=0.0, dot_spread=1.1)


def wood(rng: np.random.Generator) -> Material:
    """Varnished wood: warped grain stripes along the rows; wood is brighter in NIR than visible."""
    h, w = 256, 512
    base = np.array(rng.choice([[0.55, 0.38, 0.22], [0.68, 0.52, 0.34], [0.40, 0.26, 0.16], [0.75, 0.62, 0.45]]))
    rows = np.arange(h, dtype=np.float32)[:, None]
    warp = 6.0 * periodic_noise(rng, h, w, 30.0) + 1.5 * periodic_noise(rng, h, w, 4.0)
    period = h / int(rng.integers(14, 30))
    grain = 1 + 0.14 * np.sin(2 * np.pi * (rows + warp) / period) + 0.05 * periodic_noise(rng, h, w, 0.8)
    vis = base[None, None, :] * grain[..., None]
    nir = (0.35 + 0.5 * _grey(base)) * (1 + 0.6 * (grain - 1))
    return Material("wood", _texture(vis, nir), 0.002, gloss=0.15, shininess=25, dot_spread=1.1)


def metal(rng: np.random.Generator) -> Material:
    """Painted or brushed sheet steel: anisotropic streaks, glossy."""
    h = w = 256
    base = np.array(rng.choice([[0.55, 0.56, 0.58], [0.42, 0.47, 0.55], [0.70, 0.70, 0.66], [0.35, 0.38, 0.36]]))
    tone = 1 + 0.06 * periodic_noise(rng, h, w, (0.5, 25.0)) + 0.03 * periodic_noise(rng, h, w, 20.0)
    vis = base[None, None, :] * tone[..., None]
    nir = (0.3 + 0.45 * _grey(base)) * tone
    return Material("metal", _texture(vis, nir), 0.003, gloss=0.35, shininess=60, dot_spread=0.8)


def cardboard(rng: np.random.Generator) -> Material:
    """Kraft cardboard with corrugation, tape and carbon-ink prints (dark in NIR, unlike the kraft itself)."""
    h = w = 256
    base = np.array([0.58, 0.43, 0.28]) * rng.uniform(0.85, 1.1)
    cols = np.arange(w, dtype=np.float32)[None, :]
    tone = _mottle(rng, h, w, {0.7: 0.05, 12.0: 0.05}) + 0.03 * np.sin(2 * np.pi * cols / 2.7)
    vis = base[None, None, :] * tone[..., None]
    nir = 0.72 * tone
    y = int(rng.integers(40, 200))
    vis[y:y + 16] = np.array([0.66, 0.52, 0.34])  # packing tape
    nir[y:y + 16] = 0.78
    for _ in range(int(rng.integers(2, 5))):
        org = (int(rng.integers(5, 150)), int(rng.integers(20, 250)))
        text = "".join(rng.choice(list("ABCDEFGHKLMNPRSTUVWXZ0123456789"), int(rng.integers(3, 8))))
        ink = _text_mask((h, w), text, org, float(rng.uniform(0.5, 1.2)), 2)[::-1]  # tile rows grow upward
        vis[ink] = (0.08, 0.07, 0.06)
        nir[ink] = 0.1
    return Material("cardboard", _texture(vis, nir), 0.003, gloss=0.0, dot_spread=1.15)


def plastic(rng: np.random.Generator, rgb=None, bands: bool = False) -> Material:
    """Moulded coloured plastic (bins, cones, crates); bands=True adds white retro-reflective rings (cones)."""
    h = w = 128
    base = np.array(rgb if rgb is not None else rng.choice(
        [[0.85, 0.30, 0.06], [0.10, 0.30, 0.65], [0.15, 0.55, 0.20], [0.80, 0.75, 0.10], [0.06, 0.06, 0.07]]))
    tone = _mottle(rng, h, w, {1.0: 0.03, 10.0: 0.03})
    vis = base[None, None, :] * tone[..., None]
    nir = (0.06 if base.max() < 0.1 else 0.55 + 0.2 * base[0]) * tone  # black = carbon; dyes are NIR-transparent
    if bands:
        for row in (40, 80):
            vis[row:row + 18] = 0.9
            nir[row:row + 18] = 0.9
    return Material("plastic", _texture(vis, nir), 0.005, gloss=0.25, shininess=30, dot_spread=0.9)


def dark_fabric(rng: np.random.Generator) -> Material:
    """Dyed upholstery: dark in visible light but NIR-bright (textile dyes do not absorb at 850 nm)."""
    h = w = 128
    base = np.array(rng.choice([[0.06, 0.07, 0.10], [0.10, 0.05, 0.05], [0.08, 0.08, 0.08]]))
    weave = ((np.indices((h, w)).sum(0) % 2) * 0.12 + 0.94).astype(np.float32)
    tone = weave * _mottle(rng, h, w, {0.7: 0.08, 8.0: 0.04})
    vis = base[None, None, :] * tone[..., None]
    return Material("dark-fabric", _texture(vis, rng.uniform(0.35, 0.5) * tone), 0.002, dot_spread=1.3)


def foliage(rng: np.random.Generator) -> Material:
    """Leaves: dark green in visible light, bright in NIR (the chlorophyll red edge)."""
    h = w = 128
    leaves = _mottle(rng, h, w, {1.5: 0.35, 5.0: 0.2})
    vis = np.dstack([0.06 * leaves, 0.16 * leaves, 0.05 * leaves])
    return Material("foliage", _texture(vis, 0.55 * leaves), 0.01, gloss=0.1, shininess=15, dot_spread=1.2)


def books(rng: np.random.Generator) -> Material:
    """Shelf front: rows of dyed book spines with printed titles between wooden shelf boards (0.35 m pitch)."""
    h, w = 175, 256  # 2 mm texels: 0.35 m × 0.51 m
    vis = np.full((h, w, 3), 0.10, np.float32)  # the shadowed back of the shelf
    nir = np.full((h, w), 0.18, np.float32)
    x = 0
    while x < w:
        bw = int(rng.integers(6, 20))
        top = int(rng.integers(10, 60))
        rgb = rng.uniform(0.05, 0.8, 3)
        vis[top:h - 10, x:x + bw] = rgb
        nir[top:h - 10, x:x + bw] = 0.1 if rng.random() < 0.2 else rng.uniform(0.5, 0.85)
        vis[top + 20:top + 24, x + 1:x + bw - 1] = 0.9 - rgb
        x += bw + int(rng.integers(0, 3))
    vis[h - 10:] = [0.55, 0.40, 0.25]
    nir[h - 10:] = 0.65
    # Drawn top-down; tile rows grow upward (row 0 at the bottom of a face), so the board ends up under the books.
    return Material("books", _texture(vis[::-1], nir[::-1]), 0.002, gloss=0.05, dot_spread=1.05)


def poster(rng: np.random.Generator) -> Material:
    """A printed poster. Dye inks vanish in NIR, carbon (black) inks stay dark: NIR contrast differs from visible."""
    h, w = 320, 224
    paper = np.array(rng.choice([[0.92, 0.92, 0.90], [0.95, 0.90, 0.75], [0.80, 0.88, 0.95]]))
    vis = np.ones((h, w, 3), np.float32) * paper
    nir = np.full((h, w), 0.85, np.float32)
    for _ in range(int(rng.integers(5, 12))):
        rgb = tuple(float(c) for c in rng.uniform(0.05, 0.9, 3))
        carbon = rng.random() < 0.4
        ink_nir = float(rng.uniform(0.05, 0.25)) if carbon else float(rng.uniform(0.7, 0.85))
        if carbon:
            rgb = tuple(0.4 * c for c in rgb)
        x0, y0 = int(rng.integers(0, w - 20)), int(rng.integers(0, h - 20))
        x1, y1 = x0 + int(rng.integers(20, 140)), y0 + int(rng.integers(20, 140))
        if rng.random() < 0.5:
            cv2.rectangle(vis, (x0, y0), (x1, y1), rgb, -1)
            cv2.rectangle(nir, (x0, y0), (x1, y1), ink_nir, -1)
        else:
            r = int(rng.integers(10, 60))
            cv2.circle(vis, (x0, y0), r, rgb, -1)
            cv2.circle(nir, (x0, y0), r, ink_nir, -1)
    for row in range(int(rng.integers(3, 8))):  # headline and body text in carbon ink
        y = 30 + row * int(rng.integers(24, 40))
        text = "".join(rng.choice(list("ABCDEFGHIKLMNOPRSTUVWY "), int(rng.integers(6, 14))))
        ink = _text_mask((h, w), text, (8, y), float(rng.uniform(0.5, 1.1)), 2)
        vis[ink] = 0.05
        nir[ink] = 0.06
    cv2.rectangle(vis, (0, 0), (w - 1, h - 1), (0.1, 0.1, 0.1), 3)
    cv2.rectangle(nir, (0, 0), (w - 1, h - 1), 0.1, 3)
    return Material("poster", _texture(vis, nir), None, gloss=0.08, shininess=20, dot_spread=1.0)


def whiteboard(rng: np.random.Generator) -> Material:
    """Glossy whiteboard in an aluminium frame with dye-marker scribbles (visible, nearly gone in NIR)."""
    h, w = 240, 360
    vis = np.full((h, w, 3), 0.88, np.float32)
    nir = np.full((h, w), 0.86, np.float32)
    for _ in range(int(rng.integers(4, 10))):
        pts = np.cumsum(rng.integers(-12, 13, (int(rng.integers(5, 15)), 2)), axis=0) + [w // 2, h // 2]
        rgb = tuple(float(c) for c in rng.choice([[0.1, 0.2, 0.7], [0.7, 0.1, 0.1], [0.1, 0.5, 0.2], [0.1, 0.1, 0.1]]))
        cv2.polylines(vis, [pts.astype(np.int32)], False, rgb, 2)
        cv2.polylines(nir, [pts.astype(np.int32)], False, 0.6 if max(rgb) < 0.2 else 0.8, 2)
    vis[:8] = vis[-8:] = vis[:, :8] = vis[:, -8:] = 0.6
    nir[:8] = nir[-8:] = nir[:, :8] = nir[:, -8:] = 0.55
    return Material("whiteboard", _texture(vis, nir), None, gloss=0.5, shininess=80, dot_spread=0.75)


def door(rng: np.random.Generator) -> Material:
    """A wooden or painted door in its frame, with a metal handle and a kick plate (the texture spans the door)."""
    h, w = 410, 180  # 5 mm texels: 2.05 m × 0.9 m
    leaf = wood(rng).texture if rng.random() < 0.5 else painted_wall(rng).texture
    tex = cv2.resize(leaf, (w, h), interpolation=cv2.INTER_AREA)
    frame = np.array([0.35, 0.35, 0.36, 0.4], np.float32) * rng.uniform(0.6, 1.4)
    tex[:8] = tex[:, :8] = tex[:, -8:] = frame
    tex[h - 50:h - 8, 14:w - 14] = [0.6, 0.6, 0.62, 0.55]  # kick plate
    tex[200:212, 20:60] = [0.75, 0.75, 0.78, 0.7]  # handle
    return Material("door", tex, None, gloss=0.2, shininess=20, dot_spread=1.05)


def aruco_material(marker_id: int) -> Material:
    """An ArUco DICT_4X4_50 marker printed in carbon toner on white paper, with a one-module white quiet zone."""
    marker = cv2.aruco.generateImageMarker(_ARUCO_DICT, marker_id, ARUCO_MARKER_MODULES * _PX_PER_MODULE)
    marker = cv2.copyMakeBorder(marker, *[_PX_PER_MODULE] * 4, cv2.BORDER_CONSTANT, value=255)
    white = marker.astype(np.float32) / 255.0
    vis = np.dstack([0.04 + 0.86 * white] * 3)
    return Material(f"aruco-{marker_id}", _texture(vis, 0.05 + 0.80 * white), None, gloss=0.05, dot_spread=1.0)


MATERIAL_KINDS = {
    "painted-wall": painted_wall, "carpet": carpet, "concrete": concrete, "ceiling-tiles": ceiling_tiles,
    "wood": wood, "metal": metal, "cardboard": cardboard, "plastic": plastic, "dark-fabric": dark_fabric,
    "foliage": foliage, "books": books, "poster": poster, "whiteboard": whiteboard, "door": door,
}


def make_material(kind: str, seed: int = 0) -> Material:
    """One material of a kind in MATERIAL_KINDS, its texture drawn from `seed`."""
    return MATERIAL_KINDS[kind](np.random.default_rng(seed))


def uniform_material(visible: float, nir: float, gloss: float = 0.0, shininess: float = 10.0,
                     dot_spread: float = 1.0, name: str = "uniform") -> Material:
    """A flat grey material (for physics tests: nothing but albedo and gloss varies)."""
    tex = np.empty((4, 4, 4), np.float32)
    tex[..., :3] = visible
    tex[..., 3] = nir
    return Material(name, tex, 0.05, gloss=gloss, shininess=shininess, dot_spread=dot_spread)
