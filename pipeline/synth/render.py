"""Depth rendering with the artefacts of a time-of-flight sensor (Kinect v2).

:func:`render_background` ray-casts the static room (:class:`Box` furniture) once per
episode, :func:`splat_capsules` draws the body's capsules per frame, and
:func:`sensor_depth_mm` applies a :class:`SensorModel` (noise, quantisation, dropouts,
flying pixels, range, median filter) to give (H, W) uint16 millimetres, 0 = no reading;
:data:`SENSORS` holds the Kinect v2, structured-light and active-stereo profiles.

Method: docs/synthetic-data.md, *Sensor*.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.kinect import DEPTH_MAX_M, DEPTH_MIN_M, Intrinsics
from pipeline.synth.body import BodyGeometry


@dataclass(frozen=True)
class SensorModel:
    """Magnitudes of the time-of-flight artefacts."""

    noise_base_m: float = 0.0010  # axial noise at z = 0
    noise_quad_m: float = 0.0004  # axial noise growth per m^2
    grazing_cos: float = 0.30  # surfaces with |cos(incidence)| below this start to drop out
    dropout_rate: float = 0.002  # random missing pixels
    edge_jump_m: float = 0.08  # depth step that makes a discontinuity
    slope_jump_m: float = 0.02  # depth range over 3x3 pixels above which grazing drops out
    flying_rate: float = 1.0  # fraction of discontinuity pixels returning a mixed depth
    kind: str = "tof"  # "tof" (Kinect v2), "structured" (Kinect v1, Xtion), "stereo"
    focal_baseline_px_m: float = 0.0  # f * b of the disparity sensors, pixel * metre
    disparity_step_px: float = 0.125  # disparity quantisation (structured light)
    disparity_noise_px: float = 0.0  # std of the disparity error, pixels
    shadow: bool = False  # projector shadow / stereo occlusion band beside foreground edges
    hole_blobs: float = 0.0  # fraction of the image lost in blob-shaped holes
    fatten_px: int = 0  # foreground fattening at edges (stereo matching window), pixels
    flying_coverage: bool = True  # mixed depth weighted by the pixel's coverage and each
    #                   surface's return amplitude (else uniform between the two)
    median_px: int = 3  # side of the sensor's own median filter on the output (0 = none,
    #                   3 or 5): the on-board spatial filtering that real depth leaves with


#: sensor profiles of the renderer (name -> model); ``kinect_v2`` is the default
SENSORS: dict[str, SensorModel] = {
    "kinect_v2": SensorModel(),
    "kinect_v1": SensorModel(kind="structured", focal_baseline_px_m=0.075 * 580.0,
                             disparity_noise_px=0.07, shadow=True, hole_blobs=0.005,
                             dropout_rate=0.001),
    "xtion": SensorModel(kind="structured", focal_baseline_px_m=0.075 * 570.0,
                         disparity_noise_px=0.1, shadow=True, hole_blobs=0.005,
                         dropout_rate=0.002),
    "stereo": SensorModel(kind="stereo", focal_baseline_px_m=0.050 * 385.0,
                          disparity_noise_px=0.08, shadow=True, hole_blobs=0.01,
                          dropout_rate=0.003, fatten_px=1),
}


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in camera space (metres): min and max corners."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


def render_background(intr: Intrinsics, planes: list[tuple[np.ndarray, float]],
                      boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """Exact ray cast of the static room: depth (H, W) metres and |cos incidence| (H, W).

    planes: (unit normal n (3,), offset d) pairs, the plane n . p = d in camera space (the
    back wall, the floor); boxes: furniture, axis-aligned in camera space. Pixels that hit
    nothing get depth inf.
    """
    rays = intr.rays()  # (H, W, 3) with z = 1
    norm = np.linalg.norm(rays, axis=-1)
    depth = np.full(rays.shape[:2], np.inf)
    cos = np.ones(rays.shape[:2])
    for n, d in planes:
        rn = rays @ np.asarray(n, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(np.abs(rn) > 1e-9, d / rn, np.inf)
        hit = (t > 0) & (t < depth)
        depth = np.where(hit, t, depth)
        cos = np.where(hit, np.abs(rn) / norm, cos)
    for box in boxes:
        lo, hi = np.array(box.lo), np.array(box.hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - 0.0) / rays
            t2 = (hi - 0.0) / rays
        tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < depth)
        # face normal: the axis whose slab entry is the latest
        axis = np.argmax(np.minimum(t1, t2), axis=-1)
        face_cos = np.take_along_axis(np.abs(rays), axis[..., None], -1)[..., 0] / norm
        depth = np.where(hit, tmin, depth)
        cos = np.where(hit, face_cos, cos)
    return depth, cos


def splat_capsules(depth: np.ndarray, cos: np.ndarray, part_map: np.ndarray,
                   geom: BodyGeometry, intr: Intrinsics) -> None:
    """Z-buffer the capsules of ``geom`` into ``depth``/``cos``/``part_map`` in place.

    depth, cos: (H, W) float metres / |cos incidence|; part_map (H, W) int8, -1 = scene.
    """
    H, W = depth.shape
    f = 0.5 * (intr.fx + intr.fy)
    pa, pb = intr.project(geom.a), intr.project(geom.b)
    za, zb = geom.a[:, 2], geom.b[:, 2]
    for k in range(len(geom.radius)):
        if za[k] <= 0.1 or zb[k] <= 0.1:
            continue
        r = geom.radius[k]
        rpx = r * f / min(za[k], zb[k])
        u0 = int(max(np.floor(min(pa[k, 0], pb[k, 0]) - rpx), 0))
        u1 = int(min(np.ceil(max(pa[k, 0], pb[k, 0]) + rpx) + 1, W))
        v0 = int(max(np.floor(min(pa[k, 1], pb[k, 1]) - rpx), 0))
        v1 = int(min(np.ceil(max(pa[k, 1], pb[k, 1]) + rpx) + 1, H))
        if u0 >= u1 or v0 >= v1:
            continue
        # a row and a column of pixel coordinates broadcast to the window (no meshgrid: it
        # was a third of the splat's time, and the arithmetic is the same element-wise)
        uu = np.arange(u0, u1, dtype=np.float64)[None, :]
        vv = np.arange(v0, v1, dtype=np.float64)[:, None]
        seg = pb[k] - pa[k]
        seg2 = float(seg @ seg)
        if seg2 > 1e-12:
            t = np.clip(((uu - pa[k, 0]) * seg[0] + (vv - pa[k, 1]) * seg[1]) / seg2, 0.0, 1.0)
        else:
            t = np.zeros((v1 - v0, u1 - u0))
        du = uu - (pa[k, 0] + t * seg[0])
        dv = vv - (pa[k, 1] + t * seg[1])
        zc = za[k] + t * (zb[k] - za[k])
        rp = r * f / zc
        q = (du * du + dv * dv) / (rp * rp)
        inside = q < 1.0
        if not inside.any():
            continue
        c = np.sqrt(np.clip(1.0 - q, 0.0, 1.0))
        f_rel = geom.relief[k]
        z = zc - r * f_rel * c
        if f_rel != 1.0:  # normal of the flattened (oblate) surface
            c = 1.0 / np.sqrt(1.0 + f_rel * f_rel * q / np.maximum(1.0 - q, 1e-9))
        win_d = depth[v0:v1, u0:u1]
        closer = inside & (z < win_d)
        win_d[closer] = z[closer]
        cos[v0:v1, u0:u1][closer] = c[closer]
        part_map[v0:v1, u0:u1][closer] = geom.part[k]


def _disparity_depth(z: np.ndarray, rng: np.random.Generator,
                     sensor: SensorModel) -> tuple[np.ndarray, np.ndarray]:
    """Structured-light / stereo depth (H, W) metres and its missing pixels (H, W) bool."""
    fb = sensor.focal_baseline_px_m
    finite = np.isfinite(z) & (z > 0)
    disp = np.where(finite, fb / np.where(finite, z, 1.0), 0.0).astype(np.float32)
    missing = ~finite
    if sensor.shadow:
        # a pixel is hidden from the projector (or the second camera) when a pixel k columns
        # to its right is nearer by k pixels of disparity or more
        k_max = int(min(np.ceil(disp.max() - disp[finite].min()), 64)) if finite.any() else 0
        for k in range(1, k_max + 1):
            missing[:, :-k] |= disp[:, k:] >= disp[:, :-k] + k
    if sensor.fatten_px:  # the matching window carries the nearer surface over the edge
        kernel = np.ones((1, 2 * sensor.fatten_px + 1), np.uint8)
        near = cv2.dilate(disp, kernel)
        jump = near - disp > 0.02 * near
        disp = np.where(jump & (rng.random(z.shape, dtype=np.float32) < 0.7), near, disp)
    disp = disp + sensor.disparity_noise_px * rng.standard_normal(z.shape, dtype=np.float32)
    if sensor.kind == "structured":
        disp = np.round(disp / sensor.disparity_step_px) * sensor.disparity_step_px
    if sensor.hole_blobs > 0:  # blob-shaped holes: a smoothed random field above a level
        field = cv2.GaussianBlur(rng.standard_normal(z.shape, dtype=np.float32), (0, 0), 3.0)
        missing |= field > np.quantile(field, 1.0 - sensor.hole_blobs)
    with np.errstate(divide="ignore"):
        out = np.where(disp > 0.5, fb / np.maximum(disp, 1e-6), np.inf)
    return out.astype(np.float32), missing | (disp <= 0.5)


def sensor_depth_mm(depth: np.ndarray, cos: np.ndarray, rng: np.random.Generator,
                    sensor: SensorModel) -> np.ndarray:
    """Apply the sensor's artefacts to true depth (H, W) metres -> uint16 millimetres."""
    if sensor.kind in ("structured", "stereo"):
        z, missing = _disparity_depth(depth.astype(np.float32), rng, sensor)
        zf = np.where(np.isfinite(z), z, 0.0).astype(np.float32)
        kernel = np.ones((3, 3), np.uint8)
        steep = (cv2.dilate(zf, kernel) - cv2.erode(zf, kernel)) > sensor.slope_jump_m
        p_drop = np.where(steep, np.clip((sensor.grazing_cos - cos) / sensor.grazing_cos,
                                         0.0, 1.0) * 0.6, 0.0)
        drop = missing | (rng.random(z.shape, dtype=np.float32) < (p_drop + sensor.dropout_rate))
        drop |= ~np.isfinite(z) | (z < DEPTH_MIN_M) | (z > DEPTH_MAX_M)
        mm = np.rint(np.where(drop, 0.0, z) * 1000.0)
        return _onboard_filter(mm.astype(np.uint16), sensor)
    if sensor.kind != "tof":
        raise ValueError(f"sensor kind {sensor.kind!r}: expected tof, structured or stereo")
    z = depth.astype(np.float32)
    # flying pixels: mixed returns on both sides of a depth discontinuity
    kernel = np.ones((3, 3), np.uint8)
    zmax = cv2.dilate(z, kernel)
    zmin = cv2.erode(z, kernel)
    edge = (zmax - zmin) > sensor.edge_jump_m
    flying = edge & (rng.random(z.shape, dtype=np.float32) < sensor.flying_rate)
    alpha = rng.random(z.shape, dtype=np.float32)
    if sensor.flying_coverage:
        alpha = _coverage_mix(z, zmin, zmax, alpha, sensor.edge_jump_m, flying)
    z = np.where(flying, alpha * zmin + (1 - alpha) * zmax, z)
    sigma = sensor.noise_base_m + sensor.noise_quad_m * z * z
    z = z + sigma * rng.standard_normal(z.shape, dtype=np.float32)
    # grazing angles and random drop-outs; a surface seen edge-on loses its return only where
    # nothing nearby returns instead (silhouettes, steep slopes), not where a finger lies on
    # the palm
    steep = (zmax - zmin) > sensor.slope_jump_m
    p_drop = np.where(steep, np.clip((sensor.grazing_cos - cos) / sensor.grazing_cos, 0.0, 1.0)
                      * 0.9, 0.0)
    drop = rng.random(z.shape, dtype=np.float32) < (p_drop + sensor.dropout_rate)
    drop |= (z < DEPTH_MIN_M) | (z > DEPTH_MAX_M)
    mm = np.rint(z * 1000.0)
    mm[drop] = 0
    return _onboard_filter(mm.astype(np.uint16), sensor)


def _coverage_mix(z: np.ndarray, zmin: np.ndarray, zmax: np.ndarray, u: np.ndarray,
                  jump_m: float, where: np.ndarray | None = None) -> np.ndarray:
    """Weight (H, W) of the near surface in a mixed time-of-flight return.

    A pixel's footprint covers the near surface by c, the share of its 3 x 3 neighbourhood
    on that surface (within half a jump of the neighbourhood's nearest depth ``zmin``), give
    or take ``u`` (uniform 0..1) an eighth; each surface returns in proportion to its
    coverage and to 1 / z^2, so the mix leans towards the near surface: a gap of a pixel
    between two fingers reads near, a pixel outside a silhouette's edge mostly far.
    ``where`` (H, W) bool: the pixels to compute (the rest get 1, the near surface alone);
    the neighbourhoods are gathered for those pixels only, a few per cent of a frame.
    """
    h, w = z.shape
    out = np.ones((h, w), np.float32)
    idx = np.flatnonzero(np.ones((h, w), bool) if where is None else where)
    if idx.size == 0:
        return out
    pad = np.pad(z, 1, mode="edge").ravel()
    rows, cols = np.divmod(idx, w)
    centre = (rows + 1) * (w + 2) + cols + 1  # the pixel's index in the padded image
    limit = zmin.ravel()[idx] + 0.5 * jump_m
    near = sum((pad[centre + dv * (w + 2) + du] < limit).astype(np.float32)
               for dv in (-1, 0, 1) for du in (-1, 0, 1))
    c = np.clip(near / 9.0 + (u.ravel()[idx] - 0.5) * 0.25, 0.0, 1.0)
    wn = c / np.maximum(zmin.ravel()[idx], 0.1) ** 2
    wf = (1.0 - c) / np.maximum(zmax.ravel()[idx], 0.1) ** 2
    out.ravel()[idx] = wn / np.maximum(wn + wf, 1e-12)
    return out


def _onboard_filter(mm: np.ndarray, sensor: SensorModel) -> np.ndarray:
    """The sensor's median filter (``median_px``) on uint16 mm (H, W), no reading = 0.

    A median over the window, missing pixels counted as 0: an isolated missing or flying
    pixel inside a surface takes its neighbours' depth, a lone reading in a hole goes, and a
    silhouette's edge keeps its place (cv2.medianBlur: 16-bit input for 3 and 5 only).
    """
    if sensor.median_px == 0:
        return mm
    if sensor.median_px not in (3, 5):
        raise ValueError(f"sensor median_px {sensor.median_px}: expected 0, 3 or 5")
    return cv2.medianBlur(mm, sensor.median_px)
