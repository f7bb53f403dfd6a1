"""``espp-traffic serve [--host] [--port] [--workers N] [--data DIR]``: the REST job service.

The service is the ``api`` shell; its start-up (settings from these flags and
the environment, logging, uvicorn) is :func:`api.main.cli_serve`.
"""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("serve", help="the REST job service")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--data", metavar="DIR", default=None)
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from api.main import cli_serve

    return cli_serve(args)
