"""Rectified stereo renders of a simulated room, with the true visible features.

A ray caster per image column: walls, obstacle faces and posts are vertical, so each
column's ray meets the wall at one depth and up to four nearer posts or faces; each row
of that column is then floor, ceiling or one of those surfaces by its elevation angle
(a post or face covers only its own height band; nothing has a top face). Columns are
supersampled so edges land at sub-pixel positions, as a real camera would see them; a
smooth solid texture, an optional lens blur and Gaussian noise are added last.

Painting (see ``VerticalFeature.intensity``): going counter-clockwise along the wall
polygon, the panel from one wall feature to the next has the first feature's grey
level over that feature's height range ``[z_bottom_m, z_top_m]`` and the wall's base
grey level elsewhere, so every vertical intensity edge on a wall is a feature (door
frames and windows become bands). ``room.obstacles`` are boxes: each face of a
footprint, up to the obstacle's height, in the grey level of the feature at its first
corner. Any other feature farther than ``wall_snap_m`` from every wall is a post of
radius ``post_radius_m`` in its own grey level over its own height band.

Rig geometry (the same one :func:`roomrec_core.stereo.extract_segments` assumes): the
left camera's optical centre is on the robot's vertical axis at ``camera.height_m``
above the floor, looking along the robot's x axis; the right camera is
``camera.baseline_m`` to its right (the robot's -y). View ``k`` of a scan is taken at
heading ``2 pi k / n_views`` counter-clockwise from view 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from roomrec_core.geometry import FloatArray, Pose2
from roomrec_core.sim.rooms import SimRoom
from roomrec_core.stereo import Camera, StereoView
from roomrec_core.stereo.camera import MIN_IMAGE_PX, check_camera


@dataclass(frozen=True)
class RenderSettings:
    """How a render looks.

    Attributes
    ----------
    noise_sigma : float
        Standard deviation of the additive Gaussian image noise, grey levels (0..255).
    blur_sigma_px : float
        Gaussian lens blur in pixels; 0 for none.
    texture_amplitude : float
        Amplitude of the smooth surface texture, as a fraction of full scale.
    wall_intensity : float
        Base grey level (0..1) of the walls outside the features' height bands.
    floor_intensity, ceiling_intensity : float
        Grey levels (0..1) of floor and ceiling.
    supersample : int
        Rays per image column (anti-aliasing across columns).
    wall_snap_m : float
        A feature within this distance of a wall is painted on the wall.
    post_radius_m : float
        Radius of the post drawn for a free-standing feature.
    """

    noise_sigma: float = 1.5
    blur_sigma_px: float = 0.0
    texture_amplitude: float = 0.02
    wall_intensity: float = 0.55
    floor_intensity: float = 0.25
    ceiling_intensity: float = 0.9
    supersample: int = 4
    wall_snap_m: float = 0.02
    post_radius_m: float = 0.05


@dataclass(frozen=True)
class _Scene:
    """A room prepared for ray casting (room frame)."""

    wall_start: FloatArray  # (K, 2)
    wall_vec: FloatArray  # (K, 2)
    wall_s0: FloatArray  # (K,) perimeter coordinate of each wall's start
    panel_s: FloatArray  # (P,) sorted perimeter coordinate of the wall features
    panel_level: FloatArray  # (P,) grey level of the panel starting there
    panel_z: FloatArray  # (P, 2) height band of that panel's paint
    post_xy: FloatArray  # (Q, 2) free-standing features that are no obstacle's corner
    post_level: FloatArray  # (Q,)
    post_z: FloatArray  # (Q, 2)
    face_start: FloatArray  # (F, 2) obstacle faces (vertex k to k + 1 of a footprint)
    face_vec: FloatArray  # (F, 2)
    face_level: FloatArray  # (F,)
    face_z: FloatArray  # (F, 2) 0 to the obstacle's height
    face_owner: NDArray[np.int64]  # (F,) index of the obstacle
    height_m: float
    phases: FloatArray  # (4,) texture phases


def _wall_coordinates(room: SimRoom) -> tuple[FloatArray, FloatArray, FloatArray]:
    walls = np.asarray(room.walls_xy, dtype=np.float64)
    if walls.ndim != 2 or walls.shape[1] != 2 or len(walls) < 3:
        raise ValueError(f"room.walls_xy must be a (K>=3, 2) polygon, got {walls.shape}")
    vec = np.roll(walls, -1, axis=0) - walls
    length = np.linalg.norm(vec, axis=1)
    s0 = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    return walls, vec, s0


def _project_to_walls(
    xy: FloatArray, start: FloatArray, vec: FloatArray, s0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Perimeter coordinate (N,) and distance (N,) of each point's nearest wall point."""
    rel = xy[:, None, :] - start[None, :, :]
    lam = np.clip(
        np.einsum("nkd,kd->nk", rel, vec) / np.einsum("kd,kd->k", vec, vec)[None, :], 0.0, 1.0
    )
    foot = start[None] + lam[..., None] * vec[None]
    dist = np.linalg.norm(xy[:, None, :] - foot, axis=2)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(xy))
    length = np.linalg.norm(vec, axis=1)
    return s0[k] + lam[rows, k] * length[k], dist[rows, k]


def _classify(room: SimRoom, settings: RenderSettings) -> tuple[FloatArray, NDArray[np.int64]]:
    """Perimeter coordinate (N,) of each feature and its kind: 0 wall, 1 post, 2 obstacle corner."""
    start, vec, s0 = _wall_coordinates(room)
    xy = np.array([[f.x_m, f.y_m] for f in room.features], dtype=np.float64).reshape(-1, 2)
    s, dist = _project_to_walls(xy, start, vec, s0)
    kind = np.where(dist <= settings.wall_snap_m, 0, 1).astype(np.int64)
    for i, f in enumerate(room.features):
        for ob in room.obstacles:
            fp = np.asarray(ob.footprint_xy, dtype=np.float64)
            if f.group == ob.group and np.min(np.linalg.norm(fp - xy[i], axis=1)) <= 0.02:
                kind[i] = 2
    return s, kind


def _prepare(room: SimRoom, settings: RenderSettings, rng: np.random.Generator) -> _Scene:
    start, vec, s0 = _wall_coordinates(room)
    feats = room.features
    xy = np.array([[f.x_m, f.y_m] for f in feats], dtype=np.float64).reshape(-1, 2)
    level = np.array([f.intensity for f in feats], dtype=np.float64)
    z = np.array([[f.z_bottom_m, f.z_top_m] for f in feats], dtype=np.float64).reshape(-1, 2)
    s, kind = _classify(room, settings)
    on_wall, post = kind == 0, kind == 1
    order = np.argsort(s[on_wall], kind="stable")
    # Obstacle faces take the grey level of the feature at their first corner.
    f_start, f_vec, f_level, f_z, f_owner = [], [], [], [], []
    for n, ob in enumerate(room.obstacles):
        fp = np.asarray(ob.footprint_xy, dtype=np.float64)
        for k in range(len(fp)):
            near = [
                i
                for i, f in enumerate(feats)
                if kind[i] == 2 and f.group == ob.group and np.hypot(*(xy[i] - fp[k])) <= 0.02
            ]
            f_start.append(fp[k])
            f_vec.append(fp[(k + 1) % len(fp)] - fp[k])
            f_level.append(level[near[0]] if near else settings.wall_intensity)
            f_z.append((0.0, float(ob.height_m)))
            f_owner.append(n)
    return _Scene(
        wall_start=start,
        wall_vec=vec,
        wall_s0=s0,
        panel_s=s[on_wall][order],
        panel_level=level[on_wall][order],
        panel_z=z[on_wall][order],
        post_xy=xy[post],
        post_level=level[post],
        post_z=z[post],
        face_start=np.array(f_start, dtype=np.float64).reshape(-1, 2),
        face_vec=np.array(f_vec, dtype=np.float64).reshape(-1, 2),
        face_level=np.array(f_level, dtype=np.float64),
        face_z=np.array(f_z, dtype=np.float64).reshape(-1, 2),
        face_owner=np.array(f_owner, dtype=np.int64),
        height_m=float(room.height_m),
        phases=rng.uniform(0.0, 2.0 * math.pi, size=4),
    )


def _hit_segments(
    origin_xy: FloatArray, dirs_xy: FloatArray, start: FloatArray, vec: FloatArray
) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """Nearest hit of each ray with segments: depth (R,) (inf if none), segment, position."""
    a = start - origin_xy
    b = vec
    # Solve origin + t d = start + lam b for each ray and segment (2-D cross products).
    den = dirs_xy[:, 0:1] * b[None, :, 1] - dirs_xy[:, 1:2] * b[None, :, 0]  # (R, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a[None, :, 0] * b[None, :, 1] - a[None, :, 1] * b[None, :, 0]) / den
        lam = (a[None, :, 0] * dirs_xy[:, 1:2] - a[None, :, 1] * dirs_xy[:, 0:1]) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-6) & (lam >= 0.0) & (lam < 1.0)
    t = np.where(ok, t, np.inf)
    k = np.argmin(t, axis=1)
    rows = np.arange(len(dirs_xy))
    return t[rows, k], k.astype(np.int64), lam[rows, k] * np.linalg.norm(b[k], axis=1)


@dataclass(frozen=True)
class _Hits:
    """What each ray sees: the wall behind, and the posts and obstacle faces before it.

    Foreground arrays have shape (L, R): layer ``l`` is the ``l``-th nearest hit of each
    ray (``inf`` depth where there is none).
    """

    wall_depth: FloatArray
    wall_s: FloatArray
    fore_depth: FloatArray
    fore_level: FloatArray
    fore_z: FloatArray  # (L, R, 2) height band where the foreground is solid
    fore_along: FloatArray
    fore_owner: NDArray[np.int64]  # obstacle index, -1 for posts and nothing


# One source of foreground hits, each (R, M) (``z``: (R, M, 2)): depth, grey level, solid
# height band, texture coordinate along the surface, obstacle index (-1: none or a post).
_Layer = tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.int64]]


def _no_hits(n: int) -> _Layer:
    """A layer of ``n`` rays that meet nothing (``inf`` depth), so every ray has one."""
    return (
        np.full((n, 1), np.inf),
        np.zeros((n, 1)),
        np.zeros((n, 1, 2)),
        np.zeros((n, 1)),
        np.full((n, 1), -1, dtype=np.int64),
    )


def _face_hits(scene: _Scene, origin_xy: FloatArray, dirs_xy: FloatArray) -> _Layer:
    """Where each ray crosses each obstacle face (``inf`` depth where it does not)."""
    a = scene.face_start - origin_xy
    b = scene.face_vec
    den = dirs_xy[:, 0:1] * b[None, :, 1] - dirs_xy[:, 1:2] * b[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        tf = (a[None, :, 0] * b[None, :, 1] - a[None, :, 1] * b[None, :, 0]) / den
        lam = (a[None, :, 0] * dirs_xy[:, 1:2] - a[None, :, 1] * dirs_xy[:, 0:1]) / den
    ok = (np.abs(den) > 1e-12) & (tf > 1e-6) & (lam >= 0.0) & (lam < 1.0)
    return (
        np.where(ok, tf, np.inf),
        np.broadcast_to(scene.face_level, tf.shape),
        np.broadcast_to(scene.face_z, (*tf.shape, 2)),
        lam * np.linalg.norm(b, axis=1)[None, :],
        np.broadcast_to(scene.face_owner, tf.shape),
    )


def _post_hits(
    scene: _Scene, origin_xy: FloatArray, dirs_xy: FloatArray, post_radius_m: float
) -> _Layer:
    """Ray-circle intersection with each post (nearest root; ``inf`` depth where none)."""
    rel = scene.post_xy - origin_xy  # (Q, 2)
    dd = np.einsum("rd,rd->r", dirs_xy, dirs_xy)[:, None]
    proj = dirs_xy @ rel.T  # (R, Q)
    disc = proj**2 - dd * (np.einsum("qd,qd->q", rel, rel)[None, :] - post_radius_m**2)
    with np.errstate(invalid="ignore"):
        tq = (proj - np.sqrt(disc)) / dd
    tq = np.where((disc >= 0) & (tq > 1e-6), tq, np.inf)
    return (
        tq,
        np.broadcast_to(scene.post_level, tq.shape),
        np.broadcast_to(scene.post_z, (*tq.shape, 2)),
        tq,
        np.full(tq.shape, -1, dtype=np.int64),
    )


def _cast(
    scene: _Scene,
    origin_xy: FloatArray,
    dirs_xy: FloatArray,
    post_radius_m: float,
    *,
    max_layers: int = 4,
) -> _Hits:
    """Cast horizontal rays; ``dirs_xy`` have unit forward component (depth = ray parameter)."""
    n = len(dirs_xy)
    depth, k, along = _hit_segments(origin_xy, dirs_xy, scene.wall_start, scene.wall_vec)
    wall_s = scene.wall_s0[k] + along
    # Every post and obstacle face each ray meets: depth, grey level, band, texture coordinate.
    layers = [_no_hits(n)]
    if len(scene.face_start):
        layers.append(_face_hits(scene, origin_xy, dirs_xy))
    if len(scene.post_xy):
        layers.append(_post_hits(scene, origin_xy, dirs_xy, post_radius_m))
    t_parts, lvl_parts, z_parts, al_parts, own_parts = (list(c) for c in zip(*layers, strict=True))
    t_all = np.concatenate(t_parts, axis=1)
    t_all = np.where(t_all < depth[:, None], t_all, np.inf)  # hidden behind the wall
    n_layers = min(max_layers, t_all.shape[1])
    idx = np.argsort(t_all, axis=1)[:, :n_layers]  # (R, L) nearest first

    def pick(parts: list[np.ndarray]) -> np.ndarray:
        full = np.concatenate(parts, axis=1)
        sel = np.take_along_axis(full, idx.reshape(*idx.shape, *([1] * (full.ndim - 2))), axis=1)
        return np.moveaxis(sel, 1, 0)

    return _Hits(
        wall_depth=depth,
        wall_s=wall_s,
        fore_depth=pick([t_all]),
        fore_level=pick(lvl_parts),
        fore_z=pick(z_parts),
        fore_along=pick(al_parts),
        fore_owner=pick(own_parts),
    )


def _shade(
    scene: _Scene,
    origin_xy: FloatArray,
    yaw_rad: float,
    camera: Camera,
    width: int,
    height: int,
    settings: RenderSettings,
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Untextured grey levels (H, W) in 0..1, and at each pixel centre the depth (H, W) of
    the surface seen and the ray direction (W, 2) in the room frame."""
    ss = max(1, int(settings.supersample))
    u = (np.arange(width * ss) + 0.5) / ss - 0.5  # sub-column centres, pixels
    lateral = -(u - camera.cx) / camera.fx  # robot-left per unit forward
    c, s_ = math.cos(yaw_rad), math.sin(yaw_rad)
    dirs = np.stack([c - s_ * lateral, s_ + c * lateral], axis=1)
    hits = _cast(scene, origin_xy, dirs, settings.post_radius_m)
    tan_down = ((np.arange(height) - camera.cy) / camera.fy).astype(np.float32)[:, None]  # (H, 1)
    cam_h = np.float32(camera.height_m)

    # Grey levels per sub-column (H, W*ss) and the depth of the visible surface.
    # Walls: the panel of each sub-column, painted over its height band.
    depth = np.where(np.isfinite(hits.wall_depth), hits.wall_depth, 1e3).astype(np.float32)
    z = cam_h - depth[None, :] * tan_down
    level = np.full(len(u), settings.wall_intensity, dtype=np.float32)
    z_band: FloatArray = np.zeros((len(u), 2))
    if len(scene.panel_s):
        j = np.searchsorted(scene.panel_s, hits.wall_s, side="right") - 1  # -1: last panel
        level, z_band = scene.panel_level[j].astype(np.float32), scene.panel_z[j]
    inside = (z >= z_band[None, :, 0]) & (z <= z_band[None, :, 1])
    img = np.where(inside, level[None, :], np.float32(settings.wall_intensity))
    seen_depth = np.broadcast_to(depth[None, :], img.shape).copy()
    # Floor and ceiling: where the ray leaves the room vertically before the wall.
    with np.errstate(divide="ignore"):
        t_plane = np.where(
            tan_down > 0, cam_h / tan_down, (cam_h - np.float32(scene.height_m)) / tan_down
        )  # (H, 1) depth of the floor or ceiling hit
    floor, ceiling = z < 0.0, z > scene.height_m
    img[floor] = settings.floor_intensity
    img[ceiling] = settings.ceiling_intensity
    plane = floor | ceiling
    seen_depth = np.where(plane, t_plane, seen_depth)
    # Posts and obstacle faces in front, over their own height band, far to near.
    for layer in range(len(hits.fore_depth) - 1, -1, -1):
        cols = np.nonzero(np.isfinite(hits.fore_depth[layer]))[0]
        if len(cols) == 0:
            continue
        d_f = hits.fore_depth[layer, cols].astype(np.float32)
        zf = cam_h - d_f[None, :] * tan_down
        band = hits.fore_z[layer, cols]
        solid = (zf >= band[None, :, 0]) & (zf <= band[None, :, 1])
        img[:, cols] = np.where(solid, hits.fore_level[layer, cols][None, :], img[:, cols])
        seen_depth[:, cols] = np.where(solid, d_f[None, :], seen_depth[:, cols])
    img = img.reshape(height, width, ss).mean(axis=2)
    centre = seen_depth.reshape(height, width, ss)[:, :, ss // 2]
    dirs_c = dirs.reshape(width, ss, 2)[:, ss // 2].astype(np.float32)
    return img, centre, dirs_c


def _render_image(
    scene: _Scene,
    origin_xy: FloatArray,
    yaw_rad: float,
    camera: Camera,
    width: int,
    height: int,
    settings: RenderSettings,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    img, centre, dirs_c = _shade(scene, origin_xy, yaw_rad, camera, width, height, settings)
    cam_h = np.float32(camera.height_m)
    tan_down = ((np.arange(height) - camera.cy) / camera.fy).astype(np.float32)[:, None]
    # A smooth solid texture on whatever surface each pixel centre sees.
    hx = np.float32(origin_xy[0]) + centre * dirs_c[None, :, 0]
    hy = np.float32(origin_xy[1]) + centre * dirs_c[None, :, 1]
    hz = np.clip(cam_h - centre * tan_down, 0.0, scene.height_m)
    ph = scene.phases.astype(np.float32)
    tex = (
        np.sin(hx * np.float32(2 * math.pi / 0.13) + ph[0])
        + np.sin(hy * np.float32(2 * math.pi / 0.11) + ph[1])
    ) * np.sin(hz * np.float32(2 * math.pi / 0.17) + ph[2])
    img = (img + np.float32(0.5 * settings.texture_amplitude) * tex) * np.float32(255.0)
    if settings.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), settings.blur_sigma_px)
    if settings.noise_sigma > 0:
        img = img + rng.normal(0.0, settings.noise_sigma, size=img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render_view(
    room: SimRoom,
    room_from_robot: Pose2,
    camera: Camera,
    rng: np.random.Generator,
    *,
    width: int = 640,
    height: int = 480,
    heading_rad: float = 0.0,
    settings: RenderSettings = RenderSettings(),
) -> StereoView:
    """Render one rectified stereo pair of ``room``.

    Parameters
    ----------
    room : SimRoom
        The room (room frame, metres).
    room_from_robot : Pose2
        Where the robot stands in the room (its pose at ``heading_rad`` = 0).
    camera : Camera
        The rig; ``fx, fy, cx, cy`` must fit ``width`` x ``height``.
    rng : numpy.random.Generator
        Source of texture phases and image noise.
    width, height : int
        Image size in pixels.
    heading_rad : float
        Counter-clockwise rotation of the robot from ``room_from_robot``; stored in the view.
    settings : RenderSettings
        Noise, blur, texture and grey levels.

    Returns
    -------
    StereoView
        Grayscale uint8 images of shape (height, width).
    """
    return render_scan(
        room,
        room_from_robot.compose(Pose2(0.0, 0.0, heading_rad)),
        camera,
        rng,
        n_views=1,
        width=width,
        height=height,
        settings=settings,
        first_heading_rad=heading_rad,
    )[0]


def render_scan(
    room: SimRoom,
    room_from_scan: Pose2,
    camera: Camera,
    rng: np.random.Generator,
    *,
    n_views: int = 18,
    width: int = 640,
    height: int = 480,
    settings: RenderSettings = RenderSettings(),
    first_heading_rad: float = 0.0,
) -> list[StereoView]:
    """Render a 360-degree stereo scan: ``n_views`` pairs at equal heading steps.

    Parameters
    ----------
    room : SimRoom
        The room (room frame, metres).
    room_from_scan : Pose2
        The scan frame (the robot at view 0) expressed in the room frame.
    camera : Camera
        The rig (see the module docstring for where the cameras sit on the robot).
    rng : numpy.random.Generator
        Source of texture phases and image noise.
    n_views : int
        Number of views; view ``k`` is at heading ``2 pi k / n_views``.
    width, height : int
        Image size in pixels.
    settings : RenderSettings
        Noise, blur, texture and grey levels.
    first_heading_rad : float
        Heading stored in the first view (used by :func:`render_view`).

    Returns
    -------
    list of StereoView
        One rectified grayscale pair per view; ``heading_rad`` relative to the scan frame.
    """
    if n_views < 1:
        raise ValueError(f"n_views must be at least 1, got {n_views}")
    if width < MIN_IMAGE_PX or height < MIN_IMAGE_PX:
        raise ValueError(
            f"images must be at least {MIN_IMAGE_PX}x{MIN_IMAGE_PX} pixels, got {width}x{height}"
        )
    check_camera(camera, width=width, height=height)
    scene = _prepare(room, settings, rng)
    origin = np.array([room_from_scan.x, room_from_scan.y])
    views = []
    for k in range(n_views):
        heading = 2.0 * math.pi * k / n_views
        yaw = room_from_scan.theta + heading
        right_origin = origin + camera.baseline_m * np.array([math.sin(yaw), -math.cos(yaw)])
        left = _render_image(scene, origin, yaw, camera, width, height, settings, rng)
        right = _render_image(scene, right_origin, yaw, camera, width, height, settings, rng)
        views.append(StereoView(heading_rad=first_heading_rad + heading, left=left, right=right))
    return views


def default_camera(
    *,
    width: int = 640,
    height: int = 480,
    fov_deg: float = 55.0,
    baseline_m: float = 0.15,
    height_m: float = 1.2,
) -> Camera:
    """A rig like the memo's: ``fov_deg`` horizontal field of view, square pixels, centred."""
    fx = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    return Camera(
        fx=fx,
        fy=fx,
        cx=(width - 1) / 2.0,
        cy=(height - 1) / 2.0,
        baseline_m=baseline_m,
        height_m=height_m,
    )


def visible_features(
    room: SimRoom,
    room_from_scan: Pose2,
    camera: Camera,
    *,
    n_views: int = 18,
    width: int = 640,
    height: int = 480,
    settings: RenderSettings = RenderSettings(),
    min_length_m: float = 0.61,
    min_contrast: float = 0.05,
) -> NDArray[np.int64]:
    """Indices into ``room.features`` of the features a scan's images really show.

    Read off untextured, noise-free renders of every view: a feature counts when, in at
    least one view, both the left and the right image show, at its columns, an intensity
    step of at least ``min_contrast`` (of full scale) with the feature's surface on one
    side (its depth within 8 cm of the feature's), over rows spanning at least
    ``min_length_m`` of height (the memo's filter drops anything shorter). That accounts
    for occlusion in either camera, the image borders, and edges without contrast
    (panels of one grey, an object's side against a background of its own grey). A post
    shows two edges, at its silhouette's columns.
    """
    feats = room.features
    if not feats:
        return np.empty(0, dtype=np.int64)
    scene = _prepare(room, settings, np.random.default_rng(0))
    xy = np.array([[f.x_m, f.y_m] for f in feats], dtype=np.float64)
    _, kind = _classify(room, settings)
    radius = np.where(kind == 1, settings.post_radius_m, 0.0)
    origin = np.array([room_from_scan.x, room_from_scan.y])
    rel = xy - origin
    seen = np.zeros(len(feats), dtype=bool)
    for k in range(n_views):
        yaw = room_from_scan.theta + 2.0 * math.pi * k / n_views
        c, s_ = math.cos(yaw), math.sin(yaw)
        fwd = rel[:, 0] * c + rel[:, 1] * s_  # camera depth, both cameras
        left_m = -rel[:, 0] * s_ + rel[:, 1] * c
        todo = np.nonzero((fwd > 0.2) & ~seen)[0]
        if len(todo) == 0:
            continue
        rows_ok = np.ones((len(todo), height), dtype=bool)
        right_origin = origin + camera.baseline_m * np.array([s_, -c])
        for cam_origin, shift_m in ((origin, 0.0), (right_origin, camera.baseline_m)):
            img, depth, _ = _shade(scene, cam_origin, yaw, camera, width, height, settings)
            rows_ok &= _edge_rows(
                img, depth, fwd[todo], left_m[todo] + shift_m, radius[todo], camera, min_contrast
            )
        for n, i in enumerate(todo):
            run = _longest_run(rows_ok[n])
            seen[i] = run * fwd[i] / camera.fy >= min_length_m
    return np.nonzero(seen)[0].astype(np.int64)


def _edge_rows(
    img: NDArray[np.float32],
    depth: NDArray[np.float32],
    fwd_m: FloatArray,
    left_m: FloatArray,
    radius_m: FloatArray,
    camera: Camera,
    min_contrast: float,
    *,
    depth_tolerance_m: float = 0.08,
) -> NDArray[np.bool_]:
    """Rows (N, H) where the image shows each feature's edge (see ``visible_features``).

    Features are given in this camera's frame: depth ``fwd_m``, offset ``left_m`` to the
    left of its axis; a post (``radius_m > 0``) is looked for at both silhouette columns.
    """
    height, width = img.shape
    out = np.zeros((len(fwd_m), height), dtype=bool)
    centre = camera.cx - camera.fx * left_m / fwd_m
    half = camera.fx * radius_m / fwd_m
    for sign in (-1.0, 1.0):
        u = centre + sign * half
        a = np.floor(u).astype(np.int64) - 1  # pixels wholly on either side of the edge
        b = a + 3
        inside = (a >= 0) & (b < width)
        if sign > 0 and not np.any(radius_m > 0):
            break
        for n in np.nonzero(inside & ((radius_m > 0) | (sign < 0)))[0]:
            step = np.abs(img[:, b[n]] - img[:, a[n]]) >= min_contrast
            near = fwd_m[n] - radius_m[n]
            own = (np.abs(depth[:, a[n]] - near) <= depth_tolerance_m + radius_m[n]) | (
                np.abs(depth[:, b[n]] - near) <= depth_tolerance_m + radius_m[n]
            )
            out[n] |= step & own
    return out


def _longest_run(mask: NDArray[np.bool_]) -> int:
    """Length of the longest run of True in a 1-D mask."""
    if not mask.any():
        return 0
    padded = np.concatenate([[0], mask.astype(np.int8), [0]])
    change = np.flatnonzero(np.diff(padded))
    return int(np.max(change[1::2] - change[0::2]))


__all__ = ["RenderSettings", "default_camera", "render_scan", "render_view", "visible_features"]
