"""Image formation of every stream of the simulated D455 from one IR1 pose.

IR (per pixel, IR1 ray-cast): radiance = NIR albedo · (E_dot + E_scatter + E_nir) / π + s · grey albedo · E_vis / π
+ Blinn-Phong gloss · (E_dot + E_scatter), where s is the stereo imagers' visible-light sensitivity. Dots are cast
from the projector (a dot lands on the first surface along its ray, so occluders cast exact shadows), each with
irradiance E = P · I_dot · cos θ_i / d_p², and splatted into the camera as pixel-integrated Gaussians of fixed angular
size with a per-pixel depth test; the faint scatter lobe is shadowed with a shadow map rendered from the projector.
Then defocus (growing close to the lens) and veiling glare, auto-exposure, shot/read noise, 8-bit quantisation.

Auto-exposure: by default (ae_smoothing = 1) each frame converges on its own, so a frame depends only on the scene,
seeds and pose. With ae_smoothing < 1 the renderer keeps the previous frame's exposure and moves only that share of
the way (log exposure) per frame, like a real AE loop: frames then depend on the order they are rendered in
(reset_auto_exposure() starts over). The emitter-off IR frame shares the emitter-on frame's exposure and gain, as
the two frames of the D4xx emitter on/off mode share one AE loop; IR2 shares them too (one sensor setting).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datasets.camera import Camera
from datasets.sim.lighting import Lighting, room_irradiance
from datasets.sim.pattern import DotPattern, make_pattern
from datasets.sim.raycast import Hits, Surface, camera_rays, cast_camera, cast_rays, surface
from datasets.sim.rig import SimRig
from datasets.sim.scene import Scene
from datasets.sim.sensor import Exposure, auto_exposure, expected_dn, expose, noise_sigma_dn

DOT_VISIBLE_DN = 4.0  # a pixel is in dot_mask when the dots add at least this much (noise-free, 8-bit levels)
CLEAN_GAMMA = 2.2
NIR_FLOOD = 0.5  # the NIR target's even light, as a share of what makes a white surface full scale: walls mid-bright
MARKER_MIN_SIDE_PX = 14.0  # smaller markers are not "in view": nobody can decode them
MARKER_MAX_VIEW_ANGLE_DEG = 70.0
_DEFOCUS_LEVELS = (0.0, 0.5, 1.0, 2.0, 4.0)  # blur σ (px) of the pre-blurred layers that defocus blends between
_SHADOW_MAP_SHAPE = (120, 160)
_SHADOW_MAP_HALF_ANGLE_DEG = (60.0, 48.0)
_SPECKLE_SIGMA = 0.1  # frame-to-frame laser speckle: log-normal spread of each dot's brightness
_DOT_DEPTH_TOLERANCE = (0.02, 0.01)  # relative, absolute (m): a dot's light lands on pixels at its own depth


@dataclass
class SimFrame:
    """All streams of one simulated capture. Images are in their own camera; depth and clean are aligned to IR1.

    ir: H×W uint8 IR1 with the emitter on; ir_emitter_off: the same pose and exposure with the projector off;
    clean: H×W uint8 grey visible albedo in good light, no dots, no noise (gamma 2.2; the denoising target);
    clean_nir: H×W uint8 NIR (850 nm) albedo under an even light of NIR_FLOOD, gamma 2.2: the scene as IR1 would see
    it in a flat NIR flood, a target the dots can predict in the dark (their brightness is NIR albedo times the
    projector's light);
    dot_mask: H×W bool, pixels where projected dots are visible in IR1; color: H×W×3 uint8 RGB from the colour
    camera's own pose (IR-cut: no dots); depth: H×W uint16 millimetres aligned to IR1, 0 = no depth;
    markers: (id, 4×2 float32 corners in IR1 pixels, cv2.aruco order) of ArUco markers in view and unoccluded;
    dot_irradiance: H×W float32 irradiance of the dots on the surface seen at each IR1 pixel (before albedo, optics
    and exposure); depth_true: H×W float32 noise-free IR1 depth (m, 0 where nothing); ir_exposure / color_exposure:
    the auto-exposure results; ir2: H×W uint8 IR2 with the emitter on (only when asked for).
    """

    ir: np.ndarray
    ir_emitter_off: np.ndarray
    clean: np.ndarray
    dot_mask: np.ndarray
    color: np.ndarray
    depth: np.ndarray
    markers: list[tuple[int, np.ndarray]]
    dot_irradiance: np.ndarray
    depth_true: np.ndarray
    ir_exposure: Exposure
    color_exposure: Exposure
    ir2: np.ndarray | None = None
    clean_nir: np.ndarray | None = None


@dataclass
class _DotHits:
    """Where the projector's dots land: world points (3×N), distance from the projector (N), irradiance (N),
    the surface's dot_spread (N)."""

    points: np.ndarray
    distance: np.ndarray
    irradiance: np.ndarray
    spread: np.ndarray


@dataclass
class _IrView:
    """One IR camera's noise-free formation: depth z (H×W, inf = nothing), hit primitives, dot irradiance, and
    room light per unit level, radiance layers after optics: ambient only (emitter off), projector light, the dots."""

    z: np.ndarray
    prim: np.ndarray
    surface: Surface
    room_light: np.ndarray
    dot_irradiance: np.ndarray
    ambient: np.ndarray
    projected: np.ndarray
    dots: np.ndarray


def _luma(rgb: np.ndarray) -> np.ndarray:
    """Grey level (Rec. 601 weights) of component-first R, G, B arrays."""
    return 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]


def _erf(x: np.ndarray) -> np.ndarray:
    """Vectorised erf (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7)."""
    s = np.sign(x)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.3275911 * a)
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    return s * (1.0 - poly * np.exp(-a * a))


def _pixel_gaussian(offset: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Mean over a unit pixel of a unit-peak Gaussian of width sigma centred `offset` pixels away."""
    k = 1.0 / (np.sqrt(2.0) * sigma)
    return (np.sqrt(np.pi / 2.0) * sigma) * (_erf((offset + 0.5) * k) - _erf((offset - 0.5) * k))


class Renderer:
    """Renders every stream of the simulated D455 in `scene` under `lighting`; device_seed fixes the dot pattern
    (and with frame_seed, the noise). Construction is cheap: it builds the pattern and the ray tables."""

    def __init__(self, scene: Scene, sim_rig: SimRig, lighting: Lighting, device_seed: int,
                 ae_smoothing: float = 1.0) -> None:
        if not 0.0 < ae_smoothing <= 1.0:
            raise ValueError("ae_smoothing must be in (0, 1]")
        self.scene = scene
        self.rig = sim_rig
        self.lighting = lighting
        self.device_seed = int(device_seed)
        self.ae_smoothing = ae_smoothing
        self.pattern: DotPattern = make_pattern(self.device_seed)
        self._rays_ir = camera_rays(sim_rig.ir1)
        self._rays_ir2 = self._rays_ir if sim_rig.ir2 == sim_rig.ir1 else camera_rays(sim_rig.ir2)
        self._rays_color = camera_rays(sim_rig.color)
        rows, cols = _SHADOW_MAP_SHAPE
        fx = (cols / 2) / np.tan(np.radians(_SHADOW_MAP_HALF_ANGLE_DEG[0]))
        fy = (rows / 2) / np.tan(np.radians(_SHADOW_MAP_HALF_ANGLE_DEG[1]))
        self._shadow_camera = Camera(cols, rows, fx, fy, (cols - 1) / 2, (rows - 1) / 2)
        self._shadow_rays = camera_rays(self._shadow_camera)
        self._ir_state: Exposure | None = None
        self._color_state: Exposure | None = None

    def reset_auto_exposure(self) -> None:
        """Forget the smoothed AE state (the next frame converges from scratch)."""
        self._ir_state = self._color_state = None

    # ------------------------------------------------------------------------------------------------ public
    def render(self, T_world_ir1: np.ndarray, frame_seed: int, *, with_ir2: bool = False) -> SimFrame:
        """All streams for IR1 at pose T_world_ir1 (4×4, optical frame). Same inputs → identical bytes."""
        T_ir1 = np.asarray(T_world_ir1, np.float64)
        if T_ir1.shape != (4, 4) or not np.all(np.isfinite(T_ir1)):
            raise ValueError("T_world_ir1 must be a finite 4×4 pose")
        rig = self.rig
        streams = np.random.SeedSequence([self.device_seed, int(frame_seed)]).spawn(6)
        rng_ir, rng_off, rng_color, rng_depth, rng_speckle, rng_ir2 = (np.random.default_rng(s) for s in streams)
        T_proj = T_ir1 @ rig.T_ir1_projector
        dots = self._cast_dots(T_proj, rng_speckle)
        shadow = self._shadow_map(T_proj)

        view = self._ir_view(rig.ir1, T_ir1, self._rays_ir, dots, shadow, T_proj)
        radiance_on = view.ambient + view.projected
        exposure = auto_exposure(radiance_on, rig.ir_sensor, self._ir_state, self.ae_smoothing)
        ir = expose(radiance_on, exposure, rig.ir_sensor, rng_ir)
        ir_off = expose(view.ambient, exposure, rig.ir_sensor, rng_off)
        dot_mask = expected_dn(view.dots, exposure, rig.ir_sensor) >= DOT_VISIBLE_DN

        ir2 = None
        if with_ir2:
            view2 = self._ir_view(rig.ir2, T_ir1 @ rig.T_ir1_ir2, self._rays_ir2, dots, shadow, T_proj)
            ir2 = expose(view2.ambient + view2.projected, exposure, rig.ir_sensor, rng_ir2)

        color, color_exposure = self._color(T_ir1 @ rig.T_ir1_color, rng_color, self.lighting.visible)
        depth_true = np.where(np.isfinite(view.z), view.z, 0).astype(np.float32)
        depth = self._depth(view.z, radiance_on, exposure, rng_depth)
        if self.ae_smoothing < 1.0:
            self._ir_state, self._color_state = exposure, color_exposure
        return SimFrame(
            ir=ir, ir_emitter_off=ir_off, clean=self._clean(view), dot_mask=dot_mask,
            color=color, depth=depth, markers=self._markers(T_ir1, view.prim), dot_irradiance=view.dot_irradiance,
            depth_true=depth_true, ir_exposure=exposure, color_exposure=color_exposure, ir2=ir2,
            clean_nir=self._clean_nir(view),
        )

    # ------------------------------------------------------------------------------------------- projector
    def _cast_dots(self, T_proj: np.ndarray, rng: np.random.Generator) -> _DotHits:
        origin = T_proj[:3, 3]
        hits, dirs = cast_rays(self.scene, T_proj, self.pattern.directions)
        ok = np.isfinite(hits.t)
        surf = surface(self.scene, origin, dirs[:, ok], Hits(hits.t[ok], hits.prim[ok]), self.pattern.dot_sigma_rad)
        distance = hits.t[ok]  # unit directions: the ray parameter is the distance to the projector
        cos_incidence = np.maximum(-(surf.normals * dirs[:, ok]).sum(0), 0)
        speckle = rng.lognormal(0.0, _SPECKLE_SIGMA, distance.shape).astype(np.float32)
        irradiance = (self.lighting.emitter_power * self.pattern.intensity[ok] * cos_incidence / distance**2) * speckle
        return _DotHits(surf.points, distance, irradiance.astype(np.float32), surf.dot_spread)

    def _shadow_map(self, T_proj: np.ndarray) -> np.ndarray:
        """Depth (projector frame z) of the first surface over a pinhole grid from the projector."""
        hits, _ = cast_camera(self.scene, self._shadow_camera, T_proj, self._shadow_rays)
        return hits.t

    def _lit_by_projector(self, local: np.ndarray, shadow: np.ndarray) -> np.ndarray:
        """Whether points (projector frame, 3×N) see the projector, from the shadow map."""
        cam = self._shadow_camera
        with np.errstate(divide="ignore", invalid="ignore"):
            ix = np.rint(cam.fx * local[0] / local[2] + cam.cx)
            iy = np.rint(cam.fy * local[1] / local[2] + cam.cy)
        inside = (local[2] > 0) & (ix >= 0) & (ix < cam.width) & (iy >= 0) & (iy < cam.height)
        flat = np.where(inside, iy * cam.width + ix, 0).astype(np.intp)
        occluder = np.take(shadow.ravel(), flat)
        return inside & (local[2] <= occluder * np.float32(1.03) + np.float32(0.02))

    # -------------------------------------------------------------------------------------------- IR image
    def _splat_dots(self, dots: _DotHits, camera: Camera, T_cam: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Dot irradiance per pixel: pixel-integrated Gaussians of the dots' fixed angular size, depth-tested."""
        h, w = z.shape
        local = (T_cam[:3, :3].T @ (dots.points - T_cam[:3, 3:4].astype(np.float32))).astype(np.float32)
        front = local[2] > 0.05
        local, dist_p, irr, spread = local[:, front], dots.distance[front], dots.irradiance[front], dots.spread[front]
        u = camera.fx * local[0] / local[2] + camera.cx
        v = camera.fy * local[1] / local[2] + camera.cy
        dist_c = np.sqrt((local * local).sum(0))
        sigma = self.pattern.dot_sigma_rad * camera.fx * spread * dist_p / dist_c
        radius = int(np.clip(np.ceil(3.0 * sigma.max(initial=0.5)), 1, 4))  # 3σ, capped: the tail beyond is < 2%
        near = (u > -radius) & (u < w + radius) & (v > -radius) & (v < h + radius) & (irr > 0)
        u, v, sigma, irr, depth = u[near], v[near], sigma[near], irr[near], local[2, near]
        offsets = np.arange(-radius, radius + 1, dtype=np.float32)
        px = np.floor(u + 0.5)[:, None] + offsets
        py = np.floor(v + 0.5)[:, None] + offsets
        wx = _pixel_gaussian(px - u[:, None], sigma[:, None])
        wy = _pixel_gaussian(py - v[:, None], sigma[:, None])
        inside = ((py >= 0) & (py < h))[:, :, None] & ((px >= 0) & (px < w))[:, None, :]
        index = (np.clip(py, 0, h - 1)[:, :, None] * w + np.clip(px, 0, w - 1)[:, None, :]).astype(np.int64)
        z_pixel = np.take(z.ravel(), index)
        rel, absolute = _DOT_DEPTH_TOLERANCE
        inside &= np.abs(z_pixel - depth[:, None, None]) <= rel * depth[:, None, None] + absolute
        weight = irr[:, None, None] * wy[:, :, None] * wx[:, None, :]
        return np.bincount(index[inside], weight[inside], minlength=h * w).reshape(h, w).astype(np.float32)

    def _optics(self, layers: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Defocus (blend of pre-blurred layers by the per-pixel blur σ) then veiling glare, on an H×W×C stack."""
        optics = self.rig.optics
        with np.errstate(divide="ignore"):
            sigma = optics.defocus_px_per_dioptre * np.abs(1.0 / z - 1.0 / optics.focus_distance_m)
        sigma = np.nan_to_num(sigma, nan=0.0).astype(np.float32)
        sigma[sigma < optics.sharp_blur_px] = 0  # within the depth of field
        np.minimum(sigma, _DEFOCUS_LEVELS[-1], out=sigma)
        levels = np.array(_DEFOCUS_LEVELS, np.float32)
        below = np.clip(np.searchsorted(levels, sigma, side="right") - 1, 0, len(levels) - 2)
        frac = (sigma - levels[below]) / (levels[below + 1] - levels[below])
        out = layers * np.where(below == 0, 1 - frac, 0)[..., None]
        for k in range(1, int(below.max()) + 2):  # linear interpolation in σ between the two nearest layers
            rows = np.nonzero(((below == k) | (below == k - 1) & (frac > 0)).any(1))[0]
            if rows.size == 0:
                continue
            pad = int(np.ceil(3 * levels[k]))  # blur only the band of rows that uses this layer
            r0, r1 = rows[0], rows[-1] + 1
            blurred = cv2.GaussianBlur(layers[max(r0 - pad, 0):r1 + pad], (0, 0), float(levels[k]))
            blurred = blurred[r0 - max(r0 - pad, 0):][:r1 - r0]
            b, f = below[r0:r1], frac[r0:r1]
            weight = np.where(b == k, 1 - f, 0) + np.where(b == k - 1, f, 0)
            out[r0:r1] += blurred * weight[..., None].astype(np.float32)
        h, w = z.shape  # glare is smooth: blur it at quarter resolution
        small = cv2.resize(out, (w // 4, h // 4), interpolation=cv2.INTER_AREA)
        glare = cv2.resize(cv2.GaussianBlur(small, (0, 0), optics.glare_sigma_px / 4), (w, h))
        return (1 - optics.glare_fraction) * out + optics.glare_fraction * glare.reshape(out.shape)

    def _ir_view(self, camera: Camera, T_cam: np.ndarray, rays: np.ndarray, dots: _DotHits, shadow: np.ndarray,
                 T_proj: np.ndarray) -> _IrView:
        scene, lighting = self.scene, self.lighting
        hits, dirs = cast_camera(scene, camera, T_cam, rays)
        shape = hits.t.shape
        flat_dirs = dirs.reshape(3, -1)
        surf = surface(scene, T_cam[:3, 3], flat_dirs, Hits(hits.t.ravel(), hits.prim.ravel()), 1.0 / camera.fx)
        albedo_nir = surf.albedo[3]
        grey = _luma(surf.albedo)
        room = room_irradiance(surf.points, surf.normals, scene.lights)
        ambient = room * (albedo_nir * np.float32(lighting.nir / np.pi)
                          + grey * np.float32(self.rig.ir_visible_sensitivity * lighting.visible / np.pi))

        to_proj = T_proj[:3, 3:4].astype(np.float32) - surf.points
        inv_dist = 1 / np.sqrt((to_proj * to_proj).sum(0))
        light_dir = to_proj * inv_dist
        cos_incidence = np.maximum((surf.normals * light_dir).sum(0), 0)
        brdf = albedo_nir * np.float32(1 / np.pi)
        shiny = np.nonzero(surf.gloss > 0)[0]
        if shiny.size:
            d = flat_dirs[:, shiny]
            half = light_dir[:, shiny] - d / np.sqrt((d * d).sum(0))
            n_dot_h = np.maximum((surf.normals[:, shiny] * half).sum(0) / np.sqrt((half * half).sum(0)), 0)
            m = surf.shininess[shiny]
            # Blinn-Phong with the (m + 8) / 8π energy normalisation (Akenine-Möller et al., Real-Time Rendering).
            brdf[shiny] += surf.gloss[shiny] * (m + 8) * np.float32(1 / (8 * np.pi)) * n_dot_h**m

        local = T_proj[:3, :3].T.astype(np.float32) @ (-to_proj)
        lit = self._lit_by_projector(local, shadow)
        e_scatter = (np.float32(lighting.emitter_power) * self.pattern.scatter(local[2] * inv_dist)
                     * cos_incidence * inv_dist * inv_dist)
        e_scatter[~lit] = 0
        e_dot = self._splat_dots(dots, camera, T_cam, hits.t)
        layers = np.dstack([ambient.reshape(shape), (brdf * e_scatter).reshape(shape), brdf.reshape(shape) * e_dot])
        layers = self._optics(layers.astype(np.float32), hits.t)
        return _IrView(hits.t, hits.prim, surf, room.reshape(shape), e_dot, layers[..., 0],
                       layers[..., 1] + layers[..., 2], layers[..., 2])

    # ------------------------------------------------------------------------------------- other streams
    def render_color(self, T_world_ir1: np.ndarray, frame_seed: int, lighting: Lighting) -> np.ndarray:
        """The colour stream alone under other room light, as a paired capture of the same pose with the lights
        switched on: training targets for IR frames rendered in the dark (the noise matches render()'s stream)."""
        rng_color = np.random.default_rng(np.random.SeedSequence([self.device_seed, int(frame_seed)]).spawn(6)[2])
        T_color = np.asarray(T_world_ir1, np.float64) @ self.rig.T_ir1_color
        color, exposure = self._color(T_color, rng_color, lighting.visible)
        if self.ae_smoothing < 1.0:
            self._color_state = exposure
        return color

    def _color(self, T_color: np.ndarray, rng: np.random.Generator, visible: float) -> tuple[np.ndarray, Exposure]:
        camera, sensor = self.rig.color, self.rig.color_sensor
        hits, dirs = cast_camera(self.scene, camera, T_color, self._rays_color)
        surf = surface(self.scene, T_color[:3, 3], dirs.reshape(3, -1), Hits(hits.t.ravel(), hits.prim.ravel()),
                       1.0 / camera.fx)
        room = room_irradiance(surf.points, surf.normals, self.scene.lights)
        rgb = (surf.albedo[:3] * (room * np.float32(visible / np.pi))).reshape(3, *hits.t.shape)
        exposure = auto_exposure(_luma(rgb), sensor, self._color_state, self.ae_smoothing)
        return np.ascontiguousarray(np.moveaxis(expose(rgb, exposure, sensor, rng), 0, -1)), exposure

    @staticmethod
    def _clean(view: _IrView) -> np.ndarray:
        """Grey visible albedo under the room's lamps at office level (1), gamma-encoded: what a good camera sees."""
        grey = _luma(view.surface.albedo).reshape(view.z.shape)
        encoded = 255.0 * np.clip(grey * view.room_light, 0, 1) ** np.float32(1 / CLEAN_GAMMA)
        return np.rint(encoded).astype(np.uint8)

    @staticmethod
    def _clean_nir(view: _IrView) -> np.ndarray:
        """NIR albedo under even light, gamma-encoded like the clean target: no lamp shading, no dots, no noise."""
        nir = view.surface.albedo[3].reshape(view.z.shape)
        return np.rint(255.0 * np.clip(NIR_FLOOD * nir, 0, 1) ** np.float32(1 / CLEAN_GAMMA)).astype(np.uint8)

    def _depth(self, z: np.ndarray, radiance_on: np.ndarray, exposure: Exposure,
               rng: np.random.Generator) -> np.ndarray:
        rig, stereo = self.rig, self.rig.depth
        fx, baseline = rig.ir1.fx, rig.baseline_m
        dn = np.minimum(expected_dn(radiance_on, exposure, rig.ir_sensor), 255.0)
        k = (stereo.texture_window_px, stereo.texture_window_px)
        mean = cv2.boxFilter(dn, -1, k)
        contrast = np.sqrt(np.maximum(cv2.boxFilter(dn * dn, -1, k) - mean * mean, 0))
        textured = contrast >= stereo.min_texture_snr * noise_sigma_dn(mean, exposure, rig.ir_sensor)
        finite = np.isfinite(z)
        disparity = np.where(finite, fx * baseline / np.where(finite, z, 1.0), 0.0)
        right_col = np.arange(z.shape[1], dtype=np.float32)[None, :] - disparity  # where IR2 sees each pixel
        suffix_min = np.minimum.accumulate(right_col[:, ::-1], axis=1)[:, ::-1]
        nearer_right = np.concatenate([suffix_min[:, 1:], np.full((z.shape[0], 1), np.inf)], axis=1)
        seen_by_ir2 = (right_col >= 0) & (nearer_right >= right_col - 1.0)
        valid = finite & (z >= stereo.min_z_m) & (z <= stereo.max_z_m) & textured & seen_by_ir2
        zz = np.where(valid, z, 0).astype(np.float32)
        sigma_z = zz * zz * np.float32(stereo.subpixel_sigma_px / (fx * baseline))  # stereo: σz = z² σd / (f b)
        noisy = zz + sigma_z * rng.standard_normal(z.shape, dtype=np.float32)
        mm = np.rint(np.where(valid, noisy, 0) / rig.depth_scale)
        return np.clip(mm, 0, 65535).astype(np.uint16)

    def _markers(self, T_cam: np.ndarray, prim: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """ArUco markers facing IR1, fully inside the image, big enough to decode, with no pixel of them hidden."""
        camera = self.rig.ir1
        R, origin = T_cam[:3, :3], T_cam[:3, 3]
        found = []
        for placement in self.scene.markers:
            quad = self.scene.primitives[placement.primitive]
            to_cam = origin - quad.centre
            cos_view = quad.normal @ to_cam / np.linalg.norm(to_cam)
            if cos_view < np.cos(np.radians(MARKER_MAX_VIEW_ANGLE_DEG)):
                continue
            local = (placement.corners - origin) @ R
            if np.any(local[:, 2] < 0.1):
                continue
            uv = camera.project(local)
            if (uv.min(0) < 2).any() or uv[:, 0].max() > camera.width - 3 or uv[:, 1].max() > camera.height - 3:
                continue
            if np.min(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1)) < MARKER_MIN_SIDE_PX:
                continue
            # Sample the whole quad (quiet zone included), slightly inset, and require it to be the nearest surface.
            s = np.linspace(0.04, 0.96, 7)
            a, b = np.meshgrid(s, s)
            c = quad.corners()
            pts = (c[0][None] * ((1 - a) * (1 - b)).ravel()[:, None] + c[1][None] * (a * (1 - b)).ravel()[:, None]
                   + c[2][None] * (a * b).ravel()[:, None] + c[3][None] * ((1 - a) * b).ravel()[:, None])
            puv = np.rint(camera.project((pts - origin) @ R)).astype(int)
            if (puv.min() < 0 or puv[:, 0].max() >= camera.width or puv[:, 1].max() >= camera.height
                    or np.any(prim[puv[:, 1], puv[:, 0]] != placement.primitive)):
                continue
            found.append((placement.marker_id, uv.astype(np.float32)))
        return found
