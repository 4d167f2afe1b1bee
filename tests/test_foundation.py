"""Foundation: atomic writes, error formatting, the CLI's version and help."""

import json

import pytest
from typer.testing import CliRunner

from mrtgn import __version__
from mrtgn.cli import app
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_path, atomic_write_json, relative_path, resolve_stored, spec_hash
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


def test_stored_paths_are_relative_and_old_absolute_ones_still_resolve(tmp_path):
    run, graphs = tmp_path / "study" / "runs" / "tgn" / "seed-0", tmp_path / "data" / "graphs"
    stored = relative_path(graphs, run)
    assert stored == "../../../../data/graphs" and resolve_stored(run, stored) == graphs
    assert relative_path(run, run) == "." and resolve_stored(run, ".") == run
    assert resolve_stored(run, str(graphs)) == graphs  # an absolute path stored by an older version


def test_relocated_error_names_the_drivers_file(tmp_path):
    from mrtgn.executor import relocate_error

    err = MrtgnError("bad", path=tmp_path / "copy" / "raw" / "a.parquet", field="x")
    moved = relocate_error(err, tmp_path / "copy" / "raw", "data/raw")
    assert isinstance(moved, MrtgnError) and str(moved) == "data/raw/a.parquet: x: bad" and moved.field == "x"
    assert str(err).startswith(str(tmp_path))  # the original is left as it is
    assert relocate_error(err, tmp_path / "elsewhere", "data/raw") is err
    other = ValueError(str(tmp_path))
    assert relocate_error(other, tmp_path, "data") is other


def test_spec_hash_is_order_independent():
    assert spec_hash({"a": 1, "b": 2}) == spec_hash({"b": 2, "a": 1})
    assert spec_hash({"a": 1}) != spec_hash({"a": 2})


def test_intents_by_name():
    assert INTENT_NAMES == ("SSS", "EPS", "ASS", "Recon", "NM")
    assert INTENT_INDEX["Recon"] == 3
