"""Foundation: atomic writes, error formatting, the CLI's version and help."""

import json

import pytest
from typer.testing import CliRunner

from mrtgn import __version__
from mrtgn.cli import app
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_path, atomic_write_json, spec_hash
from mrtgn.labels import INTENT_INDEX, INTENT_NAMES


def test_version_and_help():
    runner = CliRunner()
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.stdout.strip() == f"mrtgn {__version__}"
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0 and "Usage" in res.stdout


def test_error_names_file_and_field():
    err = MrtgnError("must be positive", path="a.toml", field="duration_s")
    assert str(err) == "a.toml: duration_s: must be positive"
    assert str(MrtgnError("plain")) == "plain"


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.bin"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    atomic_write_json(target, {"b": 1, "a": [1, 2]})
    assert json.loads(target.read_text()) == {"a": [1, 2], "b": 1}


def test_spec_hash_is_order_independent():
    assert spec_hash({"a": 1, "b": 2}) == spec_hash({"b": 2, "a": 1})
    assert spec_hash({"a": 1}) != spec_hash({"a": 2})


def test_intents_by_name():
    assert INTENT_NAMES == ("SSS", "EPS", "ASS", "Recon", "NM")
    assert INTENT_INDEX["Recon"] == 3
