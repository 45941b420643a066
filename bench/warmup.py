"""Kernel warm-up: how long ``kernels.warm_up`` takes (cold: an empty numba cache; cached:
a second start), and the first recognition after it against a warm one (target: under
100 ms more), each in a fresh process as a daemon start is."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

PROBE = r"""
import json, time
import numpy as np
t0 = time.perf_counter()
from roomrec_core import Pose2, RoomModel, decide, kernels
t1 = time.perf_counter()
kernels.warm_up()
t2 = time.perf_counter()
rng = np.random.default_rng(1)
room = rng.uniform([0, 0], [10, 7], size=(150, 2))
data = Pose2(1.2, 0.4, 0.5).inverse().apply(room[:120])
models = {i: RoomModel.from_points(rng.uniform([0, 0], [10, 7], size=(150, 2)))
          for i in range(2, 9)}
models[1] = RoomModel.from_points(room)
def timed():
    t = time.perf_counter(); decide(models, data); return (time.perf_counter() - t) * 1000
first = timed()
warm = sorted(timed() for _ in range(9))[4]
print(json.dumps({"import_s": t1 - t0, "warm_up_s": t2 - t1, "first_ms": first, "warm_ms": warm}))
"""


def _run(cache_dir: str) -> dict[str, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="roomrec-numba-") as cache:
        for label in ("cold (empty cache)", "cached (second start)"):
            r = _run(cache)
            extra = r["first_ms"] - r["warm_ms"]
            print(
                f"{label:24s} warm_up {r['warm_up_s']:6.2f} s; first decide "
                f"{r['first_ms']:6.1f} ms, warm {r['warm_ms']:5.1f} ms: +{extra:.1f} ms "
                "(target < 100)",
                flush=True,
            )


if __name__ == "__main__":
    main()
