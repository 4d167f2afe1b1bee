"""Every command's ``--help`` renders, and every TOML table name its help documents survives.

Typer renders help through rich markup, where ``[recipe]`` is a markup tag and silently vanishes
unless written ``\\[recipe]``. The tables are read from the help texts the commands declare, so a
new option that names a table is checked without touching this file.
"""

from __future__ import annotations

import re
from typing import Any

import pytest
import typer
import typer.core
from typer.testing import CliRunner

from mrtgn.cli import app

runner = CliRunner()
ROOT = typer.main.get_command(app)
COMMANDS = sorted(ROOT.commands)  # type: ignore[attr-defined]  # a click group (typer vendors click)
# a TOML table name in a help text, written "[name]" or, escaped for rich, "\[name]"
TABLE = re.compile(r"\\?\[([a-z][a-z0-9_.]*)\]")
# tables the help texts name today: the check below must find at least these in the source
EXPECTED = {"simulate": {"recipe", "scenario"}, "train": {"model", "train"}}


def declared_tables(command: Any) -> set[str]:
    texts = [command.help or ""] + [getattr(p, "help", None) or "" for p in command.params]
    return {name for text in texts for name in TABLE.findall(text)}


def render_help(args: list[str]) -> str:
    res = runner.invoke(app, [*args, "--help"], env={"COLUMNS": "100", "NO_COLOR": "1"})
    assert res.exit_code == 0, res.output
    return res.output


def test_every_command_is_covered():
    assert set(EXPECTED) <= set(COMMANDS)
    assert {"simulate", "plot-scenario", "export-acmi", "build-graphs", "train", "evaluate", "experiment"} <= set(COMMANDS)
    for name, tables in EXPECTED.items():
        assert tables <= declared_tables(ROOT.commands[name])  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", COMMANDS)
def test_help_renders_every_documented_table_name(name):
    command = ROOT.commands[name]  # type: ignore[attr-defined]
    text = render_help([name])
    assert f"mrtgn {name}" in text and "--help" in text
    for option in (p for p in command.params if isinstance(p, typer.core.TyperOption)):
        assert option.opts[0] in text
    missing = sorted(t for t in declared_tables(command) if f"[{t}]" not in text)
    assert not missing, f"{name} --help lost {missing}:\n{text}"
    assert "()" not in text, text  # an emptied "([recipe])"


def test_top_level_help_lists_every_command():
    text = render_help([])
    for name in COMMANDS:
        assert name in text
