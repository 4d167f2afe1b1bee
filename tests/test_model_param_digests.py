"""Every registered model builds the same parameters, in the same order and with the same initial
values for a fixed seed, as the code before ``model/parts.py`` was split by concern (the init RNG
draws depend on the creation order; ``tests/data/param_digests.json`` was recorded from that code
with ``python tests/param_digests.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from param_digests import CONFIGS, digest

RECORDED = json.loads((Path(__file__).parent / "data" / "param_digests.json").read_text())["models"]


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_parameters_keep_their_order_and_initial_values(key):
    name, label = key.split("/")
    got = digest(name, CONFIGS[label])
    assert got["keys"] == RECORDED[key]["keys"]
    assert got["sha256"] == RECORDED[key]["sha256"]
