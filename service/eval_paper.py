"""``roomrec eval paper``: the memo's two-room experiment on simulated rooms."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("paper", help="replay the memo's experiment")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    raise SystemExit("not implemented yet")
