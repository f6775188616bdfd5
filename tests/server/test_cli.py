"""The `htlab` command: every subcommand module registers its commands, and one that does not import is an
error at start-up (a broken install), not a command that silently goes missing."""

from __future__ import annotations

import argparse

import pytest

from server import cli

COMMANDS = {"bench", "evaluate", "model", "potential", "reproduce", "search", "serve", "sweep", "train"}


def commands(parser: argparse.ArgumentParser) -> set[str]:
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return set(sub.choices)


def test_every_subcommand_is_registered():
    assert commands(cli.build_parser()) == COMMANDS


def test_a_subcommand_module_that_does_not_import_is_an_error(monkeypatch):
    monkeypatch.setattr(cli, "MODULES", [*cli.MODULES, "server.cli.not_there"])
    with pytest.raises(ModuleNotFoundError, match="server.cli.not_there"):
        cli.build_parser()
