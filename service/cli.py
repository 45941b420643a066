"""The ``roomrec`` command: the daemon, the OpenAPI export, the demo and the evaluations."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="roomrec", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    from service import commands

    commands.add_serve(sub)
    commands.add_export_openapi(sub)
    commands.add_demo(sub)

    ev = sub.add_parser("eval", help="evaluate recognition on real logs or the memo's experiment")
    ev_sub = ev.add_subparsers(dest="eval_command", required=True)
    from service import eval_carmen, eval_duplicates, eval_paper, eval_replay

    eval_carmen.add_parser(ev_sub)
    eval_duplicates.add_parser(ev_sub)
    eval_paper.add_parser(ev_sub)
    eval_replay.add_parser(ev_sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    result: int = args.func(args)
    return result


if __name__ == "__main__":
    raise SystemExit(main())
