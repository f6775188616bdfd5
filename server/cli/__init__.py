"""The `htlab` console script: serve, train, evaluate, reproduce, bench, model, potential.

Each subcommand lives in its own module (server/cli/<command>.py, bench/cli.py) and is
imported lazily, so `htlab model` does not pay for torch or FastAPI imports.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from core.spec.specs import SpecError

# subcommand -> module with add_parsers(sub) (several commands) or add_parser(sub) + run(args)
MODULES = ["server.cli.train", "server.cli.model", "server.cli.potential", "server.cli.serve", "server.cli.reproduce",
           "server.cli.sweep", "server.cli.search", "bench.cli"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="htlab", description="htlab: design heterogeneous multi-agent teams")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in MODULES:
        mod = importlib.import_module(name)  # one that does not import is a broken install: say so
        if hasattr(mod, "add_parsers"):
            mod.add_parsers(sub)
        else:
            p = mod.add_parser(sub)
            if p is not None and not p.get_default("func"):
                p.set_defaults(func=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except SpecError as e:
        print(f"htlab {args.command}: {e}", file=sys.stderr)
        rc = 2
    except KeyboardInterrupt:
        print(f"htlab {args.command}: interrupted", file=sys.stderr)
        rc = 130
    return int(rc or 0)


def run() -> None:
    sys.exit(main())
