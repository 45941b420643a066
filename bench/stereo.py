"""Stereo front end: speed of an 18-view scan, feature precision/recall, real-pair accuracy.

``python -m bench stereo``. Prints:
- the time to turn an 18-view scan of 640x480 pairs into segments (median of runs),
  with the share of each stage;
- feature precision and recall on rendered scans of several simulated rooms and poses
  (a feature is found when a groundplane point lies within one grid cell of it; recall
  over the true features within 6 m that the images show);
- recognition of stereo scans against models built from point scans of the same rooms
  (another viewpoint): the share recognized as the right room, and the pose error;
- edge-disparity accuracy on the real Middlebury "Motorcycle" pair shipped in scikit-image.
"""

from __future__ import annotations

import statistics
import time

import cv2
import numpy as np
from scipy.spatial import cKDTree

from roomrec_core.features import project_segments
from roomrec_core.grid import CELL_SIZE_M
from roomrec_core.sim import make_room, random_pose_in
from roomrec_core.sim.render import RenderSettings, default_camera, render_scan, visible_features
from roomrec_core.stereo import (
    Camera,
    StereoView,
    detect_edges,
    extract_segments,
    match_edges,
)
from roomrec_core.stereo.config import DEFAULT_CONFIG
from roomrec_core.stereo.segments import fit_segments, link_chains


def _stage_times(views: list[StereoView], camera: Camera) -> dict[str, float]:
    """Seconds spent per stage over all views (one run)."""
    cfg = DEFAULT_CONFIG
    fb = camera.fx * camera.baseline_m
    out = {"edges": 0.0, "matching": 0.0, "chains": 0.0, "segments": 0.0}
    for view in views:
        t0 = time.perf_counter()
        left, right = detect_edges(view.left), detect_edges(view.right)
        t1 = time.perf_counter()
        m = match_edges(
            left,
            right,
            width=view.left.shape[1],
            min_disparity_px=fb / cfg.max_depth_m,
            max_disparity_px=fb / cfg.min_depth_m,
        )
        t2 = time.perf_counter()
        labels = link_chains(m, left, width=view.left.shape[1])
        t3 = time.perf_counter()
        fit_segments(m, labels, camera)
        t4 = time.perf_counter()
        for key, dt in zip(out, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            out[key] += dt
    return out


def bench_speed(runs: int = 5) -> None:
    rng = np.random.default_rng(0)
    room = make_room(rng, width_m=8.0, depth_m=6.0)
    camera = default_camera(width=640, height=480)
    views = render_scan(room, random_pose_in(room, rng), camera, rng, n_views=18)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        segments = extract_segments(views, camera)
        times.append(time.perf_counter() - t0)
    stages = _stage_times(views, camera)
    total = sum(stages.values())
    split = ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in stages.items())
    print(
        f"18-view scan, 640x480: median {statistics.median(times):.3f} s over {runs} runs "
        f"(min {min(times):.3f}, max {max(times):.3f}; target < 2 s); {len(segments)} segments"
    )
    print(f"  stages: {split}")


def bench_features(n_scans: int = 8) -> None:
    camera = default_camera(width=640, height=480)
    looks = {
        "clean": RenderSettings(),
        "noisy+blur": RenderSettings(noise_sigma=4.0, blur_sigma_px=1.0, texture_amplitude=0.04),
    }
    for look, render_settings in looks.items():
        rec, prec, n_true, n_found = [], [], 0, 0
        for seed in range(n_scans):
            rng = np.random.default_rng(100 + seed)
            shape = "L" if seed % 3 == 2 else "rect"
            room = make_room(
                rng, width_m=rng.uniform(4.0, 10.0), depth_m=rng.uniform(3.5, 7.0), shape=shape
            )
            pose = random_pose_in(room, rng)
            views = render_scan(room, pose, camera, rng, settings=render_settings)
            points = project_segments(extract_segments(views, camera))
            truth = pose.inverse().apply([[f.x_m, f.y_m] for f in room.features])
            shown = visible_features(room, pose, camera, settings=render_settings)
            near = shown[np.linalg.norm(truth[shown], axis=1) <= 6.0]
            if len(points) == 0:
                rec.append(0.0)
                continue
            d_true, _ = cKDTree(points).query(truth[near])
            d_found, _ = cKDTree(truth).query(points)
            rec.append(float(np.mean(d_true <= CELL_SIZE_M)))
            prec.append(float(np.mean(d_found <= CELL_SIZE_M)))
            n_true += len(near)
            n_found += len(points)
        print(
            f"features, {look}, {n_scans} rooms x 18 views: recall {np.mean(rec):.3f} "
            f"(min {np.min(rec):.3f}; {n_true} true features within 6 m), precision "
            f"{np.mean(prec):.3f} (min {np.min(prec):.3f}; {n_found} points)"
        )


def bench_recognition(n_rooms: int = 6) -> None:
    from roomrec_core import recognize
    from roomrec_core.model import RoomModel
    from roomrec_core.sim import scan

    camera = default_camera(width=640, height=480)
    rng = np.random.default_rng(300)
    rooms = [
        make_room(
            rng,
            width_m=float(rng.uniform(4.0, 10.0)),
            depth_m=float(rng.uniform(3.5, 7.0)),
            shape="L" if i % 3 == 2 else "rect",
        )
        for i in range(n_rooms)
    ]
    # Each room's model: one points scan (its frame is the room frame).
    model_poses = [random_pose_in(room, rng) for room in rooms]
    models = {
        i: RoomModel.from_points(scan(room, pose, rng))
        for i, (room, pose) in enumerate(zip(rooms, model_poses, strict=True))
    }
    right, right_points, wrong, wrong_points, errors_m, errors_deg = 0, 0, 0, 0, [], []
    for i, room in enumerate(rooms):
        pose = random_pose_in(room, rng)  # the stereo scan's room_from_scan
        views = render_scan(room, pose, camera, rng)
        points = project_segments(extract_segments(views, camera))
        try:
            decision = recognize.decide(models, points)
            baseline = recognize.decide(models, scan(room, pose, rng))  # a points scan there
        except NotImplementedError:
            print("recognition: roomrec_core.recognize.decide is still a stub; skipped")
            return
        right_points += baseline.outcome == "recognized" and baseline.room_id == i
        wrong_points += baseline.outcome == "recognized" and baseline.room_id != i
        wrong += decision.outcome == "recognized" and decision.room_id != i
        if decision.outcome == "recognized" and decision.room_id == i and decision.match:
            right += 1
            d_m, d_rad = decision.match.pose.distance_to(model_poses[i].inverse() @ pose)
            errors_m.append(d_m)
            errors_deg.append(float(np.degrees(d_rad)))
    pose_text = (
        f"; pose error median {np.median(errors_m):.3f} m / {np.median(errors_deg):.2f} deg, "
        f"max {np.max(errors_m):.3f} m / {np.max(errors_deg):.2f} deg"
        if errors_m
        else ""
    )
    print(
        f"recognition, 18-view stereo scans vs {n_rooms} points-scan models (other viewpoints): "
        f"{right}/{n_rooms} right room, {wrong} wrong{pose_text}; points scans from the same "
        f"poses: {right_points}/{n_rooms} right, {wrong_points} wrong"
    )


def bench_real_pair() -> None:
    try:
        from skimage import data

        left_rgb, right_rgb, disp = data.stereo_motorcycle()
    except Exception as exc:  # any failure means: not available offline
        print(f"real pair: skimage.data.stereo_motorcycle() not available ({exc})")
        return
    left = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
    right = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
    t0 = time.perf_counter()
    m = match_edges(
        detect_edges(left),
        detect_edges(right),
        width=left.shape[1],
        min_disparity_px=0.0,
        max_disparity_px=80.0,
    )
    dt = time.perf_counter() - t0
    truth = np.asarray(disp, dtype=np.float64)[
        m.row, np.clip(np.rint(m.x_left).astype(int), 0, left.shape[1] - 1)
    ]
    known = np.isfinite(truth)
    err = np.abs(m.disparity_px[known] - truth[known])
    print(
        f"real pair (Middlebury 2014 Motorcycle, 741x500): {len(m)} matched edge pixels, "
        f"{known.sum()} with ground truth; within 1 px {np.mean(err <= 1.0):.3f}, "
        f"within 0.5 px {np.mean(err <= 0.5):.3f}, median error {np.median(err):.3f} px, "
        f"{dt:.3f} s"
    )


def main() -> None:
    bench_speed()
    bench_features()
    bench_recognition()
    bench_real_pair()


if __name__ == "__main__":
    main()
