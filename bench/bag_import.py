"""``roomrec import bag`` end to end: read a bag, cut it into station views, send them.

The committed intel log (910 scans, Intel Research Lab) is written as a rosbag2 MCAP bag
(:mod:`roomrec_eval.carmen_bag`); a real daemon (child process, default settings, SQLite on
disk in a temp dir) on loopback takes the import. Measured: the time to read and cut the bag,
and the import's throughput in station views per second (read + cut + send, end to end), with
the outcomes and the wrong recognitions (the bag's odometry is the corrected poses).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from roomrec_client import Client
from roomrec_core.datasets.carmen import read_scans
from roomrec_eval.bag import bag_views, read_bag, send_views
from roomrec_eval.carmen_bag import write_bag
from roomrec_eval.launch import daemon_process
from roomrec_eval.replay import RoomFrames

LOG = Path(__file__).resolve().parents[1] / "examples" / "intel-corrected.log.gz"


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="roomrec-bench-bag-") as work:
        root = Path(work)
        bag_path = write_bag(root / "intel-mcap", read_scans(LOG), fmt="mcap")
        with daemon_process(db_path=root / "roomrec.db", log_path=root / "daemon.log") as d:
            t0 = time.perf_counter()
            views = bag_views(read_bag(bag_path, scan_topic="/scan", odom_topic="/odom"))
            t_read = time.perf_counter() - t0
            with Client(d.base_url) as client:
                report = send_views(client, views, robot_id="bench")
            total = time.perf_counter() - t0
    print(f"bag read and cut: {len(views)} station views in {t_read:.2f} s")
    print(f"import: {report.summary()}")
    frames = RoomFrames()  # the bag's odometry is the log's corrected poses: the truth
    checked = [frames.check(a, v) for a, v in zip(report.answers, views, strict=True)]
    wrong = sum(1 for c in checked if c is not None and c.wrong)
    print(f"wrong recognitions (against the corrected poses): {wrong}")
    print(f"end to end: {len(views) / total:.1f} views/s ({total:.1f} s)")


if __name__ == "__main__":
    main()
