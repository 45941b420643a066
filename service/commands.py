"""Sub-commands of ``roomrec`` that run the daemon: serve, export-openapi, demo."""

from __future__ import annotations

import argparse
from typing import Any


def add_serve(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("serve", help="run the daemon")
    p.set_defaults(func=lambda args: 1)


def add_export_openapi(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("export-openapi", help="print the OpenAPI document")
    p.set_defaults(func=lambda args: 1)


def add_demo(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser("demo", help="see the system work in one command")
    p.set_defaults(func=lambda args: 1)
