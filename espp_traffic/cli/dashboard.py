"""``espp-traffic dashboard DIR [--out FILE]``: a results folder as one self-contained HTML page.

The page is built by the ``dashboards`` shell (:func:`dashboards.build.cli_dashboard`,
default ``DIR/dashboard.html``; it prints the path written).
"""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("dashboard", help="CSV statistics -> one self-contained HTML file")
    p.add_argument("dir")
    p.add_argument("--out", metavar="FILE", default=None)
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from dashboards.build import cli_dashboard

    return cli_dashboard(args)
