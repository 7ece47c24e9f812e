"""CPU rendering of tabletop scenes with open3d's raycasting (one ray per pixel, no upsampling).

Outputs per view: perfect depth (float32 metres, camera z), a stereo-like depth (noise that grows
with depth, disparity quantisation, edge and occlusion dropout, -1 where invalid, like
Jacquard's ``stereo_depth``), an object-id map, and RGB with Lambertian shading, cast shadows,
random colours and procedural textures on the objects and the table.

World frame: table plane ``z = 0``, z up, metres. Camera frame: OpenCV (x right, y down, z
forward). The camera looks down at the scene from 0.3-1.0 m, tilted up to 10 degrees.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from cmacf_viz.core.camera import Intrinsics
from cmacf_viz.data.synth.objects import SceneObject

HFOV_DEG = 40.0  # horizontal field of view of the synthetic camera (square pixels)
CAMERA_HEIGHT_RANGE_M = (0.3, 1.0)
MAX_TILT_DEG = 10.0
TABLE_HALF_SIZE_M = 3.0  # the table fills every pixel, as the plane does in Jacquard
STEREO_BASELINE_RANGE_M = (0.05, 0.075)
DEPTH_QUANTUM_M = 2.0**-14  # perfect depth is stored in steps of 0.06 mm, like a z-buffer


@dataclass(frozen=True, slots=True)
class Lighting:
    """The ranges of the look's light: one directional light with a cast shadow plus ambient.

    Each range is drawn once per view (uniform), in the same order whatever the ranges, so two
    sets that differ only in lighting have the same scenes, depth and labels.
    """

    elevation_deg: tuple[float, float] = (40.0, 80.0)
    ambient: tuple[float, float] = (0.25, 0.45)  # share of the light that is ambient
    shadow_strength: float = 0.85  # share of the direct light a cast shadow takes away
    shadow_softness: float = 1.0  # penumbra width, relative to the default (a larger light is softer)


DEFAULT_LIGHTING = Lighting()
SENSOR_NOISE = 0.6  # std of the luminance noise added to RGB, in 8-bit levels
STEREO_FINE_NOISE = 0.15  # per-pixel part of the disparity noise (the rest is correlated over ~8 px)

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True, slots=True)
class Camera:
    """Pinhole camera: ``rotation`` columns are the camera axes in world coordinates."""

    intrinsics: Intrinsics
    rotation: npt.NDArray[np.float64]
    position: npt.NDArray[np.float64]

    def pixel_rays(self) -> npt.NDArray[np.float32]:
        """``(H, W, 6)`` rays through pixel centres; direction has camera-z length 1, so the
        hit distance *is* the depth along the optical axis."""
        k = self.intrinsics
        xs = ((np.arange(k.width) - k.cx) / k.fx).astype(np.float32)
        ys = ((np.arange(k.height) - k.cy) / k.fy).astype(np.float32)
        r = self.rotation.astype(np.float32)
        rays = np.empty((k.height, k.width, 6), np.float32)
        rays[..., :3] = self.position.astype(np.float32)
        rays[..., 3:] = xs[None, :, None] * r[:, 0] + ys[:, None, None] * r[:, 1] + r[:, 2]
        return rays

    def project(self, points: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """World points ``(..., 3)`` to pixel coordinates ``(..., 2)`` and camera depth ``(...)``."""
        p = (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation
        k = self.intrinsics
        z = p[..., 2]
        uv = np.stack([k.fx * p[..., 0] / z + k.cx, k.fy * p[..., 1] / z + k.cy], axis=-1)
        return uv, z

    def to_dict(self) -> dict[str, object]:
        return {
            "intrinsics": self.intrinsics.to_dict(),
            "rotation": np.round(self.rotation, 9).tolist(),
            "position": np.round(self.position, 9).tolist(),
        }


def synth_intrinsics(size: int) -> Intrinsics:
    """The synthetic camera: ``HFOV_DEG`` across the width, principal point at the centre."""
    return Intrinsics.default_for(size, size, hfov_deg=HFOV_DEG)


def make_camera(rng: np.random.Generator, size: int, objects: Sequence[SceneObject]) -> Camera:
    """A camera looking down at the objects, far enough that they fill 30-70 % of the width."""
    lo = np.min([o.mesh.bounds[0] for o in objects], axis=0) if objects else np.full(3, -0.05)
    hi = np.max([o.mesh.bounds[1] for o in objects], axis=0) if objects else np.full(3, 0.05)
    extent = float(max(hi[0] - lo[0], hi[1] - lo[1], 0.03))
    fill = rng.uniform(0.3, 0.7)
    tan_half = np.tan(np.deg2rad(HFOV_DEG) / 2)
    height = float(np.clip(extent / fill / (2 * tan_half) + hi[2], *CAMERA_HEIGHT_RANGE_M))
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]) + np.append(rng.normal(0, 0.01, 2), 0)
    tilt, azimuth = np.deg2rad(rng.uniform(0, MAX_TILT_DEG)), rng.uniform(0, 2 * np.pi)
    direction = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    position = target + direction * height / np.cos(tilt)
    forward = -direction
    roll = rng.uniform(0, 2 * np.pi)
    ref = np.array([np.cos(roll), np.sin(roll), 0.0])
    right = ref - ref.dot(forward) * forward
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return Camera(synth_intrinsics(size), np.column_stack([right, down, forward]), position)


# -- procedural textures ------------------------------------------------------------------------
def noise_texture(rng: np.random.Generator, res: int = 256, octaves: int = 5, base: int = 4) -> F32:
    """Tileable fractal value noise in [0, 1]: wrap-padded random grids, bicubically upsampled.

    ``res`` must be divisible by ``base * 2**(octaves - 1)`` so every octave tiles exactly.
    """
    out = np.zeros((res, res), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = base * 2**o
        scale = res // cells
        grid = np.pad(rng.random((cells, cells), dtype=np.float32), 2, mode="wrap")
        big = cv2.resize(grid, ((cells + 4) * scale, (cells + 4) * scale), interpolation=cv2.INTER_CUBIC)
        out += amp * big[2 * scale:2 * scale + res, 2 * scale:2 * scale + res]
        total += amp
        amp *= 0.55
    out /= total
    lo, hi = np.percentile(out, [1, 99])
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0, 1).astype(np.float32)


def sample_texture(tex: F32, u: npt.ArrayLike, v: npt.ArrayLike) -> F32:
    """Bilinear lookup of a tiling texture at texel coordinates (any shape)."""
    u = np.asarray(u, dtype=np.float32)
    shape, n = u.shape, u.size
    cols = 1024  # cv2.remap wants both map sides below 32767
    pad = (-n) % cols
    mx = np.pad(np.mod(u.reshape(-1), tex.shape[1]), (0, pad)).reshape(-1, cols)
    my = np.pad(np.mod(np.asarray(v, dtype=np.float32).reshape(-1), tex.shape[0]), (0, pad)).reshape(-1, cols)
    out = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1)[:n].reshape(shape)


def random_colour(rng: np.random.Generator, sat: tuple[float, float] = (0.3, 0.95), val: tuple[float, float] = (0.25, 0.95)) -> npt.NDArray[np.float32]:
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sat), rng.uniform(*val))
    return np.array([r, g, b], np.float32)


TABLE_STYLES = ("concrete", "wood", "tiles", "cloth", "plain")
OBJECT_STYLES = ("plain", "plain", "stripes", "checker", "noise", "two-tone")


def table_albedo(rng: np.random.Generator, xy: npt.NDArray[np.float64]) -> tuple[F32, str]:
    """Albedo ``(N, 3)`` of the table at world points ``xy``, one random style per scene."""
    style = str(rng.choice(TABLE_STYLES))
    noise = noise_texture(rng, 256, octaves=5, base=4)
    period = rng.uniform(0.3, 0.8)  # metres covered by one tile of the noise texture
    n = sample_texture(noise, xy[:, 0] / period * 255, xy[:, 1] / period * 255)[:, None]
    if style == "concrete":
        grey = rng.uniform(0.45, 0.85)
        base = np.array([grey, grey, grey * rng.uniform(0.95, 1.05)], np.float32)
        alb = base * (0.85 + 0.25 * n)
    elif style == "wood":
        base = np.array(colorsys.hsv_to_rgb(rng.uniform(0.05, 0.11), rng.uniform(0.35, 0.7), rng.uniform(0.35, 0.8)), np.float32)
        a = rng.uniform(0, np.pi)
        along = xy[:, 0] * np.cos(a) + xy[:, 1] * np.sin(a)
        grain = 0.5 + 0.5 * np.sin(2 * np.pi * (along / rng.uniform(0.012, 0.035) + 4 * n[:, 0]))
        alb = base * (0.8 + 0.25 * grain[:, None].astype(np.float32))
    elif style == "tiles":
        base, grout = random_colour(rng, (0.0, 0.4), (0.5, 0.95)), random_colour(rng, (0.0, 0.2), (0.2, 0.6))
        pitch = rng.uniform(0.04, 0.12)
        fx, fy = np.mod(xy[:, 0] / pitch, 1.0), np.mod(xy[:, 1] / pitch, 1.0)
        line = ((fx < 0.04) | (fy < 0.04))[:, None]
        alb = np.where(line, grout, base * (0.92 + 0.1 * n))
    elif style == "cloth":
        base = random_colour(rng, (0.2, 0.7), (0.3, 0.8))
        fine = sample_texture(noise, xy[:, 0] * 1500, xy[:, 1] * 1500)[:, None]
        weave = 0.5 + 0.25 * (np.sin(xy[:, 0] * 800)[:, None] + np.sin(xy[:, 1] * 800)[:, None])
        alb = base * (0.8 + 0.12 * fine + 0.1 * weave.astype(np.float32))
    else:
        alb = np.broadcast_to(random_colour(rng, (0.0, 0.5), (0.3, 0.95)), (len(xy), 3)) * (0.95 + 0.08 * n)
    return np.clip(alb, 0, 1).astype(np.float32), style


def object_albedo(rng: np.random.Generator, local: npt.NDArray[np.float64]) -> tuple[F32, str]:
    """Albedo ``(N, 3)`` at object-local points: the pattern moves with the object."""
    style = str(rng.choice(OBJECT_STYLES))
    c1 = random_colour(rng)
    c2 = random_colour(rng)
    if style == "stripes":
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        f = np.sin(2 * np.pi * local @ axis / rng.uniform(0.006, 0.025)) > 0
    elif style == "checker":
        pitch = rng.uniform(0.008, 0.03)
        f = np.floor(local / pitch).astype(np.int64).sum(axis=1) % 2 == 0
    elif style == "noise":
        tex = noise_texture(rng, 128, octaves=4, base=4)
        s = 255 / rng.uniform(0.03, 0.1)
        t = sample_texture(tex, (local[:, 0] + 0.6 * local[:, 2]) * s, (local[:, 1] + 0.4 * local[:, 2]) * s)
        return (c1 * (1 - t[:, None]) + c2 * t[:, None]).astype(np.float32), style
    elif style == "two-tone":
        f = local[:, 2] > rng.uniform(-0.01, 0.01)
    else:
        return np.broadcast_to(c1, (len(local), 3)).astype(np.float32), style
    return np.where(f[:, None], c1, c2).astype(np.float32), style


# -- scene and rendering --------------------------------------------------------------------------
class RayScene:
    """An open3d raycasting scene of the table and the objects; ids: 0 table, k+1 object k."""

    def __init__(self, objects: Sequence[SceneObject]) -> None:
        import open3d as o3d  # lazily: open3d is heavy and only the data layer needs it

        self._o3c = o3d.core
        self.scene = o3d.t.geometry.RaycastingScene()
        s = TABLE_HALF_SIZE_M
        table_v = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], np.float32)
        table_f = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
        ids = [self.scene.add_triangles(self._o3c.Tensor(table_v), self._o3c.Tensor(table_f))]
        self.vertex_normals: list[npt.NDArray[np.float32]] = [np.tile([0, 0, 1], (4, 1)).astype(np.float32)]
        self.faces: list[npt.NDArray[np.int64]] = [table_f.astype(np.int64)]
        for obj in objects:
            m = obj.mesh
            ids.append(self.scene.add_triangles(
                self._o3c.Tensor(np.ascontiguousarray(m.vertices, np.float32)),
                self._o3c.Tensor(np.ascontiguousarray(m.faces, np.uint32)),
            ))
            self.vertex_normals.append(np.asarray(m.vertex_normals, np.float32))
            self.faces.append(np.asarray(m.faces, np.int64))
        self.lut = np.full(max(ids) + 2, -1, np.int32)  # geometry id -> 0 table, k+1 object k
        self.lut[np.asarray(ids)] = np.arange(len(ids), dtype=np.int32)

    def cast(self, rays: npt.NDArray[np.float32]) -> dict[str, npt.NDArray]:
        """First hits: ``t`` (inf if none), ``id`` (-1 none, 0 table, k+1 object k), face
        ``normal``, barycentric ``uv`` and ``prim``."""
        r = self.scene.cast_rays(self._o3c.Tensor(np.ascontiguousarray(rays, np.float32)))
        gid = r["geometry_ids"].numpy()
        ids = self.lut[np.minimum(gid, len(self.lut) - 1)]  # INVALID_ID (2**32 - 1) -> the -1 slot
        return {"t": r["t_hit"].numpy(), "id": ids, "normal": r["primitive_normals"].numpy(),
                "uv": r["primitive_uvs"].numpy(), "prim": r["primitive_ids"].numpy()}

    def occluded(self, rays: npt.NDArray[np.float32], tfar: float = np.inf, tnear: float = 0.0) -> npt.NDArray[np.bool_]:
        r = self.scene.test_occlusions(self._o3c.Tensor(np.ascontiguousarray(rays, np.float32)), tnear=tnear, tfar=tfar)
        return r.numpy().astype(bool)

    def smooth_normals(self, hits: dict[str, npt.NDArray], mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
        """Interpolated vertex normals where close to the face normal (keeps box edges sharp)."""
        normals = hits["normal"].copy()
        for k in range(1, len(self.faces)):
            sel = mask & (hits["id"] == k)
            if not sel.any():
                continue
            tri = self.faces[k][hits["prim"][sel]]
            uv = hits["uv"][sel]
            vn = self.vertex_normals[k]
            n = (1 - uv[:, :1] - uv[:, 1:2]) * vn[tri[:, 0]] + uv[:, :1] * vn[tri[:, 1]] + uv[:, 1:2] * vn[tri[:, 2]]
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
            face = normals[sel]
            normals[sel] = np.where((np.sum(n * face, axis=1) > 0.85)[:, None], n, face)
        return normals


@dataclass(slots=True)
class RenderedView:
    """One rendered view; ``ids``: 0 table, k+1 object k."""

    camera: Camera
    rgb: npt.NDArray[np.uint8]
    depth: F32
    stereo_depth: F32
    ids: npt.NDArray[np.int32]
    points: F32  # (H, W, 3) world hit points
    meta: dict[str, object]

    @property
    def height_map(self) -> F32:
        """Height of the visible surface above the table, per pixel (metres)."""
        return self.points[..., 2]

    @property
    def mask(self) -> npt.NDArray[np.uint8]:
        """Binary object mask as Jacquard stores it (0 / 255)."""
        return np.where(self.ids > 0, 255, 0).astype(np.uint8)


def _subgrid(h: int, w: int, sub: int) -> npt.NDArray[np.int64]:
    """Flat indices of every ``sub``-th pixel in both directions."""
    return (np.arange(0, h, sub)[:, None] * w + np.arange(0, w, sub)[None, :]).reshape(-1)


def _upsample(grid: npt.NDArray[np.float32], h: int, w: int, sub: int, nearest: bool) -> npt.NDArray[np.float32]:
    gh, gw = grid.shape[:2]
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    big = cv2.resize(grid, (gw * sub, gh * sub), interpolation=interp)
    return big[:h, :w]


def aux_stride(width: int) -> int:
    """Shadow and stereo-occlusion rays are cast on every 2nd pixel from 512 px up (those masks
    are blurred or dilated anyway); depth, ids and normals always use one ray per pixel."""
    return 2 if width >= 512 else 1


def shade(scene: RayScene, objects: Sequence[SceneObject], hits: dict[str, npt.NDArray], points: F32,
          shape: tuple[int, int], rng: np.random.Generator, lighting: Lighting = DEFAULT_LIGHTING
          ) -> tuple[npt.NDArray[np.uint8], F32, dict[str, object]]:
    """Lambertian RGB with a cast shadow from one directional light plus ambient light.

    Returns the image, the shading normals and a description of the look.
    """
    h, w = shape
    ids = hits["id"]
    table = ids <= 0
    sub = aux_stride(w)
    grid = _subgrid(h, w, sub)
    gh, gw = len(range(0, h, sub)), len(range(0, w, sub))
    # the table's albedo is smooth at the pixel scale: evaluate it on the auxiliary grid (under
    # the objects too, where it is overwritten) and upsample bilinearly
    coarse, table_style = table_albedo(rng, points[grid, :2])
    albedo = _upsample(coarse.reshape(gh, gw, 3), h, w, sub, nearest=False).reshape(-1, 3) if sub > 1 else coarse
    styles = []
    for k, obj in enumerate(objects, start=1):
        sel = ids == k
        if not sel.any():
            styles.append("hidden")
            continue
        w2l = obj.world_to_local.astype(np.float32)
        local = points[sel] @ w2l[:3, :3].T + w2l[:3, 3]
        alb, style = object_albedo(rng, local)
        albedo[sel] = alb
        styles.append(style)
        obj.appearance["style"] = style
    normals = scene.smooth_normals(hits, ids > 0)
    elev, azim = np.deg2rad(rng.uniform(*lighting.elevation_deg)), rng.uniform(0, 2 * np.pi)
    light = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)], np.float32)
    lam = np.full(len(ids), light[2], np.float32)
    obj_px = ~table
    lam[obj_px] = np.clip(normals[obj_px] @ light, 0, 1)
    gp, gn = points[grid], normals[grid]
    rays = np.empty((len(grid), 6), np.float32)
    rays[:, :3] = gp + gn * 1e-4
    rays[:, 3:] = light
    shadow = scene.occluded(rays, tnear=1e-4).astype(np.float32)
    shadow[lam[grid] <= 0] = 0.0
    shadow_img = _upsample(shadow.reshape(gh, gw), h, w, sub, nearest=False)
    shadow_img = cv2.GaussianBlur(shadow_img, (0, 0), max(0.6, 1.2 * w / 512) * lighting.shadow_softness)
    ambient = np.float32(rng.uniform(*lighting.ambient))
    tint = np.array([1.0, rng.uniform(0.95, 1.02), rng.uniform(0.88, 1.05)], np.float32)
    direct = lam.reshape(h, w) * (1 - lighting.shadow_strength * shadow_img) * np.float32(1.15 * (1 - ambient))
    yy = ((np.arange(h, dtype=np.float32) - h / 2) ** 2)[:, None]
    xx = ((np.arange(w, dtype=np.float32) - w / 2) ** 2)[None, :]
    vignette = 1 - np.float32(rng.uniform(0.05, 0.2)) * (yy + xx) / np.float32(0.5 * (w * w + h * h))
    gain = (ambient + direct) * vignette
    img = albedo.reshape(h, w, 3) * (gain[..., None] * tint * 255)
    img = cv2.GaussianBlur(img, (0, 0), 0.5)  # the single ray per pixel leaves jagged edges
    img += rng.standard_normal((h, w, 1), dtype=np.float32) * np.float32(SENSOR_NOISE)
    rgb = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    return rgb, normals, {"table_style": table_style, "object_styles": styles, "light_elevation_deg": float(np.rad2deg(elev))}


def stereo_depth(scene: RayScene, camera: Camera, depth: F32, points: F32, normals: F32,
                 rng: np.random.Generator) -> tuple[F32, dict[str, object]]:
    """Simulated active-stereo depth: -1 where a stereo matcher would fail.

    * Noise in disparity (so depth noise grows with z squared), spatially correlated over a few
      pixels plus a per-pixel part, then disparity quantised to 1/8 px (few distinct depths,
      as in Jacquard's stereo files).
    * Occlusion: pixels whose point the second camera (baseline along camera x) cannot see.
    * Edge dropout: a random 1-2 px band (scaled with the image) at depth discontinuities loses
      most pixels, in patches; grazing surfaces and random specks drop out too.
    """
    h, w = depth.shape
    k = camera.intrinsics
    baseline = rng.uniform(*STEREO_BASELINE_RANGE_M)
    fb = np.float32(k.fx * baseline)
    sigma_px = np.float32(rng.uniform(0.04, 0.12))
    coarse = cv2.resize(rng.standard_normal((max(h // 8, 2), max(w // 8, 2)), dtype=np.float32), (w, h),
                        interpolation=cv2.INTER_CUBIC)
    noise = 0.9 * coarse + STEREO_FINE_NOISE * rng.standard_normal((h, w), dtype=np.float32)
    disparity = np.round((fb / depth + sigma_px * noise) * 8) / 8
    out = (fb / disparity).astype(np.float32)
    # second-camera occlusion, on the auxiliary grid
    sub = aux_stride(w)
    grid = _subgrid(h, w, sub)
    right = (camera.position + camera.rotation[:, 0] * baseline).astype(np.float32)
    rays = np.empty((len(grid), 6), np.float32)
    rays[:, :3] = right
    rays[:, 3:] = points[grid] - right
    gh, gw = len(range(0, h, sub)), len(range(0, w, sub))
    occl = scene.occluded(rays, tfar=0.995).astype(np.float32).reshape(gh, gw)
    occl = _upsample(occl, h, w, sub, nearest=True) > 0.5
    # depth discontinuities
    gx = cv2.Sobel(depth, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(depth, cv2.CV_32F, 0, 1, ksize=3)
    edge = ((gx * gx + gy * gy) > (8 * 0.004) ** 2).astype(np.uint8)
    band = int(rng.integers(1, 3)) * max(1, round(w / 512))
    edge = cv2.dilate(edge, np.ones((2 * band + 1, 2 * band + 1), np.uint8)) > 0
    view = -(camera.rotation[:, 2]).astype(np.float32)
    grazing = np.abs(normals.reshape(h, w, 3) @ view) < 0.2
    # matchers fail in patches, not pixel by pixel: a smooth random field picks where
    blob = cv2.resize(rng.random((max(h // 4, 2), max(w // 4, 2)), dtype=np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    u = rng.random((h, w), dtype=np.float32)
    specks = cv2.dilate((u < 0.0003).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    drop = occl | (edge & (blob > 0.35)) | (grazing & (blob < 0.5)) | specks
    out[drop] = -1.0
    info = {"baseline_m": float(baseline), "disparity_noise_px": float(sigma_px), "invalid_fraction": float(drop.mean())}
    return out, info


def render_view(objects: Sequence[SceneObject], camera: Camera, rng: np.random.Generator, scene: RayScene | None = None,
                lighting: Lighting = DEFAULT_LIGHTING) -> RenderedView:
    """Render one view of ``objects`` seen by ``camera`` under ``lighting``."""
    scene = scene or RayScene(objects)
    k = camera.intrinsics
    rays = camera.pixel_rays().reshape(-1, 6)
    hits = scene.cast(rays)
    t = hits["t"]
    if not np.all(np.isfinite(t)):
        raise RuntimeError("synthetic camera sees past the table; camera placement is wrong")
    points = rays[:, :3] + rays[:, 3:] * t[:, None]
    # the stored depth is rounded to DEPTH_QUANTUM_M (Jacquard's perfect depth is quantised
    # too); labels use the exact hit points
    depth = (np.round(t / DEPTH_QUANTUM_M) * DEPTH_QUANTUM_M).astype(np.float32).reshape(k.height, k.width)
    rgb, normals, shade_info = shade(scene, objects, hits, points, (k.height, k.width), rng, lighting)
    stereo, stereo_info = stereo_depth(scene, camera, depth, points, normals, rng)
    ids = hits["id"].reshape(k.height, k.width).astype(np.int32)
    meta = {"camera": camera.to_dict(), **shade_info, "stereo": stereo_info}
    return RenderedView(camera, rgb, depth, stereo, ids, points.reshape(k.height, k.width, 3), meta)
