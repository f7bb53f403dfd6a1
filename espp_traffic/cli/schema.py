"""``espp-traffic schema [--out FILE]``: the JSON Schema of a batch spec file.

Every scenario parameter with its unit, range, default and the forms it takes
(a value, a list, a distribution), the registered planners (plugins included)
and the planner parameters by name. Editors validate and complete YAML specs
with it, for example with a first line
``# yaml-language-server: $schema=batch-spec.schema.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("schema", help="print the JSON Schema of batch spec files")
    p.add_argument("--out", metavar="FILE", help="write it to FILE instead of printing it")
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from espp_traffic.batch.spec import batch_spec_json_schema

    text = json.dumps(batch_spec_json_schema(), indent=2) + "\n"
    if args.out:
        target = Path(args.out)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        print(f"wrote {target}")
    else:
        print(text, end="")
    return 0
