"""The ``roomrec`` command: the daemon, the OpenAPI export, the demo, the API keys and the
evaluations."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="roomrec", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    from service import commands, keys

    commands.add_serve(sub)
    commands.add_export_openapi(sub)
    keys.add_parser(sub)
    # The demo and the evaluations are not the daemon: they live in roomrec_eval, the one
    # place the service names it. An install without it (the daemon's image) still serves.
    try:
        from roomrec_eval.cli import add_subcommands
    except ModuleNotFoundError as exc:
        if exc.name != "roomrec_eval":
            raise
    else:
        add_subcommands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    result: int = args.func(args)
    return result


if __name__ == "__main__":
    raise SystemExit(main())
