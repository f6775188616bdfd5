"""`htlab model --preset NAME [--json]`: print the model's tables.

Fire and rescue transitions for every joint capability 0..kmax (kmax >= 10),
observation and communication tables, the initial distribution, and the
scenario itself. Without --json, readable tables.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

from core.model.table_views import model_json, model_text
from core.spec.presets import PRESETS, get_preset


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "model", help="print the model's tables for a preset",
        description="Print the transition, observation and communication tables of a preset's scenario.",
    )
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="disaster-relief", metavar="NAME",
                   help=f"one of: {', '.join(PRESETS)} (default: disaster-relief)")
    p.add_argument("--json", action="store_true", help="print JSON instead of readable tables")
    p.add_argument("--agents", type=int, default=None, metavar="N",
                   help="team size the joint-capability range is built for (default: the preset's team)")


def run(args: argparse.Namespace) -> int:
    try:
        preset = get_preset(args.preset)
    except KeyError as e:
        print(f"htlab model: {e.args[0]}", file=sys.stderr)
        return 2
    n = preset.team.n if args.agents is None else args.agents
    if not 1 <= n <= 16:
        print(f"htlab model: --agents must be in 1..16, got {n}", file=sys.stderr)
        return 2
    if args.json:
        out = dumps(model_json(preset.scenario, n)) + "\n"
    else:
        out = f"Preset {preset.name}: {preset.description}\n" + model_text(preset.scenario, n)
    try:
        sys.stdout.write(out)
        sys.stdout.flush()
    except BrokenPipeError:  # `htlab model | head`: the reader left, nothing more to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


_NUMBERS = re.compile(r"\[\s*((?:-?[0-9.eE+-]+,\s*)*-?[0-9.eE+-]+)\s*\]")


def dumps(data) -> str:
    """Indented JSON with every innermost list of numbers (a matrix row) on one line."""
    def row(m: re.Match) -> str:
        return "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]"

    return _NUMBERS.sub(row, json.dumps(data, indent=1))


def main(argv: list[str] | None = None) -> int:
    """`python -m server.cli.model ...`, the same command without the htlab wrapper."""
    p = argparse.ArgumentParser(prog="htlab model")
    _add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
