"""ScenarioGraph: one scenario's temporal interaction graph, and its on-disk ``.npz`` format.

The file is a plain, uncompressed NumPy ``.npz`` of dense arrays (no pickled objects; strings
are fixed-width unicode arrays), readable with ``numpy.load(path)`` alone. Every array, with
shape, dtype and units, is listed in ``dataset/README.md``.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES
from mrtgn.errors import MrtgnError
from mrtgn.io import atomic_path
from mrtgn.labels import INTENT_NAMES, ROLE_NAMES

GRAPH_FORMAT_VERSION = 1
"""Bumped whenever the stored arrays or a feature definition change (forces a rebuild)."""

_ARRAY_FIELDS: dict[str, tuple[int, str]] = {
    # name: (ndim, dtype)
    "time": (1, "float64"),
    "agent_ids": (1, "int64"),
    "node_features": (3, "float32"),
    "edge_features": (4, "float32"),
    "active": (2, "bool"),
    "first_sample": (2, "bool"),
    "team": (2, "int64"),
    "intent": (2, "int64"),
    "phase": (2, "int64"),
    "role": (2, "int64"),
}

TRACK_START = "track_start"
"""Optional array of a graph file: written only when the scenario has track starts."""


@dataclass
class ScenarioGraph:
    """Dense temporal interaction graph of one scenario (T samples x N agents).

    Edge i -> j of sample t is ``edge_features[t, i, j]``; edges exist between every pair of
    distinct agents active at t (``active[t, i] & active[t, j] & i != j``), all others are zeros.
    Labels are -1 where an agent is inactive (``phase``/``role`` also -1 where unknown).
    """

    scenario_id: str
    time: np.ndarray  # (T,) float64, s
    agent_ids: np.ndarray  # (N,) int64
    node_features: np.ndarray  # (T, N, 10) float32, raw physical units
    edge_features: np.ndarray  # (T, N, N, 11) float32, raw physical units
    active: np.ndarray  # (T, N) bool
    first_sample: np.ndarray  # (T, N) bool: no previous sample, turn rate/acceleration = 0
    team: np.ndarray  # (T, N) int64
    intent: np.ndarray  # (T, N) int64, index into intent_names
    phase: np.ndarray  # (T, N) int64, 1..3, 0 = NM, -1 unknown / inactive
    role: np.ndarray  # (T, N) int64, index into role_names, -1 unknown / inactive
    source_format: str = "mrtgn"
    node_feature_names: tuple[str, ...] = NODE_FEATURE_NAMES
    edge_feature_names: tuple[str, ...] = EDGE_FEATURE_NAMES
    intent_names: tuple[str, ...] = INTENT_NAMES
    role_names: tuple[str, ...] = ROLE_NAMES
    path: Path | None = field(default=None, compare=False)
    track_start: np.ndarray | None = None
    """``(T, N)`` bool or None: True where a new track starts in a reused agent slot (observed
    tables of the ``radar`` level), so a model resets that agent's memory there; None (files
    without it) means no resets beyond the scenario's start."""

    @property
    def num_samples(self) -> int:
        return int(self.time.shape[0])

    @property
    def num_agents(self) -> int:
        return int(self.agent_ids.shape[0])

    @property
    def has_phases(self) -> bool:
        """Whether the source labels phases (the published dataset does not)."""
        return bool(np.any(self.phase[self.active] >= 0))

    @property
    def num_edges(self) -> int:
        """Directed edges over all samples: sum_t n_t (n_t - 1)."""
        n = self.active.sum(axis=1).astype(np.int64)
        return int(np.sum(n * (n - 1)))

    def edge_mask(self) -> np.ndarray:
        """``(T, N, N)`` bool: edge i -> j exists at t."""
        a = self.active
        return a[:, :, None] & a[:, None, :] & ~np.eye(self.num_agents, dtype=bool)


def save_scenario(graph: ScenarioGraph, path: str | Path) -> None:
    """Write ``graph`` to ``path`` (.npz, uncompressed) atomically."""
    arrays: dict[str, np.ndarray] = {
        name: np.ascontiguousarray(getattr(graph, name), dtype=dtype) for name, (_, dtype) in _ARRAY_FIELDS.items()
    }
    arrays.update(
        format_version=np.array(GRAPH_FORMAT_VERSION, dtype=np.int64),
        scenario_id=np.array(graph.scenario_id),
        source_format=np.array(graph.source_format),
        node_feature_names=np.array(graph.node_feature_names),
        edge_feature_names=np.array(graph.edge_feature_names),
        intent_names=np.array(graph.intent_names),
        role_names=np.array(graph.role_names),
    )
    if graph.track_start is not None:
        arrays[TRACK_START] = np.ascontiguousarray(graph.track_start, dtype=bool)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


MEMMAP_ARRAYS: tuple[str, ...] = ("node_features", "edge_features")
"""Large arrays that :func:`load_scenario` maps from the file instead of reading (see there)."""


def _memmap_member(path: Path, zf: zipfile.ZipFile, name: str) -> np.ndarray | None:
    """Read-only memory map of an uncompressed ``.npy`` member of a zip, or None if compressed."""
    info = zf.getinfo(name + ".npy")
    if info.compress_type != zipfile.ZIP_STORED:
        return None
    with open(path, "rb") as fh:
        fh.seek(info.header_offset)
        local = fh.read(30)  # zip local file header; name and extra-field lengths at bytes 26..30
        fh.seek(info.header_offset + 30 + int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little"))
        version = np.lib.format.read_magic(fh)
        reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = reader(fh)
        offset = fh.tell()
    return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran else "C")


def load_scenario(path: str | Path, mmap: bool = True) -> ScenarioGraph:
    """Read one graph file written by :func:`save_scenario`; checks names, shapes and dtypes.

    With ``mmap`` the node and edge feature arrays are read-only memory maps of the file (the
    edges are most of its bytes), so loading a whole dataset is instant and the operating system
    pages features in as windows need them; other arrays are read into memory.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            raw = {key: data[key] for key in data.files if not (mmap and key in MEMMAP_ARRAYS)}
            if mmap:
                for key in MEMMAP_ARRAYS:
                    if key in data.files:
                        mapped = _memmap_member(path, data.zip, key)
                        raw[key] = data[key] if mapped is None else mapped
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise MrtgnError(f"not a readable graph file ({err})", path=path) from None
    version = int(raw.get("format_version", -1))
    if version != GRAPH_FORMAT_VERSION:
        raise MrtgnError(
            f"graph format version {version}, expected {GRAPH_FORMAT_VERSION}: rebuild with build-graphs",
            path=path, field="format_version",
        )
    for name, (ndim, dtype) in _ARRAY_FIELDS.items():
        if name not in raw:
            raise MrtgnError("missing array", path=path, field=name)
        if raw[name].ndim != ndim or raw[name].dtype != np.dtype(dtype):
            raise MrtgnError(f"expected {ndim}-d {dtype}, got {raw[name].ndim}-d {raw[name].dtype}", path=path, field=name)
    t, n = raw["active"].shape
    expected = {"time": (t,), "agent_ids": (n,), "node_features": (t, n, len(NODE_FEATURE_NAMES)),
                "edge_features": (t, n, n, len(EDGE_FEATURE_NAMES))}
    for name, shape in expected.items():
        if raw[name].shape != shape:
            raise MrtgnError(f"shape {raw[name].shape}, expected {shape}", path=path, field=name)
    track_start = raw.get(TRACK_START)
    if track_start is not None and (track_start.dtype != np.dtype(bool) or track_start.shape != (t, n)):
        raise MrtgnError(f"expected ({t}, {n}) bool, got {track_start.shape} {track_start.dtype}", path=path,
                         field=TRACK_START)
    names = {key: tuple(str(s) for s in raw[key]) for key in
             ("node_feature_names", "edge_feature_names", "intent_names", "role_names")}
    if names["intent_names"] != INTENT_NAMES:
        raise MrtgnError(f"intent names {names['intent_names']} differ from {INTENT_NAMES}", path=path, field="intent_names")
    return ScenarioGraph(
        scenario_id=str(raw["scenario_id"]),
        source_format=str(raw["source_format"]),
        path=path,
        track_start=track_start,
        **{name: raw[name] for name in _ARRAY_FIELDS},
        **names,
    )
