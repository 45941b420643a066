"""Write the example stereo scan: 18 rendered 640x480 pairs, ``meta.json`` and ``truth.json``.

Run from the repository root: ``.venv/bin/python examples/stereo/make_example.py``. The
scan is deterministic (fixed seeds); ``meta.json`` is the ``meta`` part of
``POST /v1/scans/stereo`` and names the image parts ``left00`` .. ``right17``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from roomrec_core.geometry import Pose2
from roomrec_core.sim import make_room
from roomrec_core.sim.render import RenderSettings, default_camera, render_scan

HERE = Path(__file__).resolve().parent


def make_example(
    out_dir: Path = HERE,
    *,
    seed: int = 7,
    width: int = 640,
    height: int = 480,
    n_views: int = 18,
    noise_sigma: float = 0.5,
) -> dict[str, object]:
    """Render the example scan into ``out_dir``; returns the ``meta`` document written."""
    rng = np.random.default_rng(seed)
    room = make_room(rng, width_m=7.0, depth_m=5.0, name="example-office")
    room_from_scan = Pose2(2.4, 1.9, 0.6)
    camera = default_camera(width=width, height=height)
    views = render_scan(
        room,
        room_from_scan,
        camera,
        np.random.default_rng(seed + 1),
        n_views=n_views,
        width=width,
        height=height,
        settings=RenderSettings(noise_sigma=noise_sigma),
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    meta_views = []
    for k, view in enumerate(views):
        names = {"left": f"left{k:02d}", "right": f"right{k:02d}"}
        for side, name in names.items():
            image = view.left if side == "left" else view.right
            cv2.imwrite(str(out_dir / f"{name}.png"), image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        meta_views.append({"heading_deg": round(math.degrees(view.heading_rad), 6), **names})
    meta: dict[str, object] = {
        "robot_id": "example-robot",
        "mode": "localize",
        "camera": {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "baseline_m": camera.baseline_m,
            "height_m": camera.height_m,
        },
        "views": meta_views,
    }
    (out_dir / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    # The truth, to check an answer against: where the robot stood and the room's features
    # (room frame), for reference only; the server never sees this file.
    truth = {
        "room": room.name,
        "room_from_scan": {
            "x": room_from_scan.x,
            "y": room_from_scan.y,
            "theta": room_from_scan.theta,
        },
        "walls_xy": np.asarray(room.walls_xy).round(4).tolist(),
        "features_xy": [[round(f.x_m, 4), round(f.y_m, 4)] for f in room.features],
    }
    (out_dir / "truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    return meta


if __name__ == "__main__":
    make_example()
