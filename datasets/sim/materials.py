"""Surface finishes: the Material type (a textured, mip-mapped visible + NIR albedo) and the procedural library of
the finishes the scene library builds rooms from, kept apart from the geometry that carries them (scene.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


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
