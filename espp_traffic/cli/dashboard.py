"""``espp-traffic dashboard DIR [--out FILE] [--plotly-js inline|external]``: a results folder
as one HTML page (self-contained by default; ``external`` writes ``plotly.min.js`` beside it).

The page is built by the ``dashboards`` shell (:func:`dashboards.build.cli_dashboard`,
default ``DIR/dashboard.html``; it prints the path written).
"""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("dashboard", help="CSV statistics -> one self-contained HTML file")
    p.add_argument("dir")
    p.add_argument("--out", metavar="FILE", default=None)
    p.add_argument(
        "--plotly-js",
        choices=("inline", "external"),
        default="inline",
        help="inline: one self-contained page (default); external: the page loads "
        "plotly.min.js, written beside it",
    )
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from dashboards.build import cli_dashboard

    return cli_dashboard(args)
