"""The one typed-TOML reader (mrtgn.tomlio): every error is one line naming the file and the key."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from typing import Literal

import pytest

from mrtgn import tomlio
from mrtgn.errors import MrtgnError


@dataclass(frozen=True)
class Cfg:
    size: int
    rate: float = 0.5
    mode: Literal["a", "b"] = "a"
    flag: bool = False
    names: tuple[str, ...] = ()
    limit: int | None = None

    def __post_init__(self):
        if self.size < 1:
            raise MrtgnError("must be >= 1", field="size")


def test_read_toml_errors_name_the_file(tmp_path):
    with pytest.raises(MrtgnError, match=r"nope.toml: spec not found$"):
        tomlio.read_toml(tmp_path / "nope.toml", what="spec")
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [\n")
    with pytest.raises(MrtgnError, match=r"bad.toml: not valid TOML: "):
        tomlio.read_toml(bad)
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(MrtgnError, match=r"bad.toml: cannot read file: not UTF-8 text"):
        tomlio.read_toml(bad)
    good = tmp_path / "good.toml"
    good.write_text("[a]\nb = 1\n")
    assert tomlio.read_toml(good) == {"a": {"b": 1}}


@pytest.mark.parametrize("table, message", [
    ({"size": 2, "colour": 1}, "f.toml: cfg.colour: unknown key (known: flag, limit, mode, names, rate, size)"),
    ({}, "f.toml: cfg.size: missing required field"),
    ({"size": True}, "f.toml: cfg.size: expected int, got bool True"),
    ({"size": 2, "rate": "x"}, "f.toml: cfg.rate: expected float, got str 'x'"),
    ({"size": 2, "mode": "c"}, "f.toml: cfg.mode: expected one of 'a', 'b', got 'c'"),
    ({"size": 2, "flag": 1}, "f.toml: cfg.flag: expected bool, got int 1"),
    ({"size": 2, "names": ["a", 3]}, "f.toml: cfg.names[1]: expected str, got int 3"),
    ({"size": 2, "limit": 1.5}, "f.toml: cfg.limit: expected int, got float 1.5"),
    ({"size": 0}, "f.toml: cfg.size: must be >= 1"),  # the dataclass's own check, named in the file
])
def test_dataclass_from_table_errors(table, message):
    with pytest.raises(MrtgnError) as err:
        tomlio.dataclass_from_table(Cfg, table, path="f.toml", section="cfg")
    assert str(err.value) == message


def test_dataclass_from_table_converts():
    cfg = tomlio.dataclass_from_table(Cfg, {"size": 2, "rate": 1, "names": ["x"]}, path="f.toml", section="cfg")
    assert cfg == Cfg(size=2, rate=1.0, names=("x",)) and isinstance(cfg.rate, float)
    assert tomlio.dataclass_from_table(Cfg, {"flag": True}, path=None, section="cfg", base=cfg).flag


def test_typed_scalars_and_lists():
    assert tomlio.typed(3, float, "f.toml", "a") == 3.0
    with pytest.raises(MrtgnError, match=r"^f.toml: a.b: must be >= 1, got 0$"):
        tomlio.typed(0, int, "f.toml", "a.b", minimum=1)
    with pytest.raises(MrtgnError, match=r"^f.toml: a: unknown value 'z' \(known: x, y\)$"):
        tomlio.typed("z", str, "f.toml", "a", choices=("x", "y"))
    assert tomlio.typed_list([1, 2], int, "f.toml", "k") == (1, 2)
    for value, message in (("1", "f.toml: k: expected a list of int, got str"), ([], "f.toml: k: must not be empty"),
                           ([1, 1], "f.toml: k: contains duplicates"),
                           ([1, "2"], "f.toml: k[1]: expected int, got str '2'")):
        with pytest.raises(MrtgnError) as err:
            tomlio.typed_list(value, int, "f.toml", "k")
        assert str(err.value) == message
    with pytest.raises(MrtgnError, match=r"^f.toml: t.x: unknown key \(known: a\)$"):
        tomlio.check_keys({"x": 1}, ("a",), "f.toml", "t")


def test_sim_stays_torch_free():
    code = "import sys, mrtgn.tomlio, mrtgn.sim.scenario, mrtgn.sim.recipe; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
