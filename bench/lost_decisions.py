"""Every lost-mode decision on the four real logs, to check that a change of the index or of
``decide`` leaves them alone.

Run with ``python -m bench.lost_decisions OUT.json [BEFORE.json]`` (not part of ``make bench``:
about 30 s of CPU on an idle machine, minutes on a busy one). It runs ``roomrec eval carmen
--prerank-keep 8`` on the four logs, split and leave-out (708 queries), writes each query's
outcome and room to ``OUT.json`` and, given the file of an earlier run, prints how many
decisions are the same (and the ones that are not). Skipped with a message when
``../shared/data/carmen`` is absent.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Literal

from roomrec_eval.carmen import evaluate

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "carmen"
LOGS = ("intel", "aces", "csail", "freiburg-101")
PROTOCOLS: tuple[Literal["split", "leave-out"], ...] = ("split", "leave-out")


def decisions() -> dict[str, list[list[object]]]:
    """``log/protocol`` -> ``[query index, outcome, room id]`` of every query."""
    out: dict[str, list[list[object]]] = {}
    for log in LOGS:
        for protocol in PROTOCOLS:
            r = evaluate(DATA / f"{log}-corrected.log.gz", prerank_keep=8, protocol=protocol)
            out[f"{log}/{protocol}"] = [[q.index, q.outcome, q.room_id] for q in r.results]
            print(f"  {log} {protocol}: {len(r.results)} queries in {r.seconds:.0f} s", flush=True)
    return out


def compare(before: dict[str, list[list[object]]], after: dict[str, list[list[object]]]) -> int:
    """Print the decisions that differ and the count of equal ones; returns the differing."""
    same = total = 0
    for key, rows in before.items():
        for old, new in zip(rows, after.get(key, []), strict=False):
            total += 1
            same += old == new
            if old != new:
                print(f"  {key}: {old} -> {new}")
    print(f"  {same} of {total} decisions the same")
    return total - same


def main(argv: list[str]) -> int:
    if not DATA.is_dir():
        print(f"  skipped: {DATA} is absent (the four Carmen logs)")
        return 0
    if not argv:
        print("usage: python -m bench.lost_decisions OUT.json [BEFORE.json]")
        return 2
    t0 = time.process_time()
    found = decisions()
    Path(argv[0]).write_text(json.dumps(found))
    print(f"  {sum(map(len, found.values()))} decisions, {time.process_time() - t0:.0f} s CPU")
    if len(argv) > 1:
        return 1 if compare(json.loads(Path(argv[1]).read_text()), found) else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
