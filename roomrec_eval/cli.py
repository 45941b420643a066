"""The ``roomrec`` sub-commands that live here: ``demo``, ``eval carmen|replay|bag|duplicates|
paper`` and ``import bag``. ``service.cli`` mounts them on its parser with
:func:`add_subcommands`."""

from __future__ import annotations

from typing import Any


def add_subcommands(sub: Any) -> None:
    """Register ``demo``, ``eval`` (with its five evaluations) and ``import`` (``bag``) on the
    sub-parsers ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned for the ``roomrec`` command.
    """
    from roomrec_eval import bag, bag_eval, carmen, demo, duplicates, paper, replay

    demo.add_parser(sub)
    ev = sub.add_parser("eval", help="evaluate recognition on real logs or the memo's experiment")
    ev_sub = ev.add_subparsers(dest="eval_command", required=True)
    carmen.add_parser(ev_sub)
    duplicates.add_parser(ev_sub)
    paper.add_parser(ev_sub)
    replay.add_parser(ev_sub)
    bag_eval.add_parser(ev_sub)
    bag.add_parser(sub)
