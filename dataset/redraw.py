"""Fresh observation draws of an observed graph folder's scenarios, for training (issue 23).

A graph folder built with ``build-graphs --observation`` holds one draw of the sensor's noise
per scenario. A model trained on it sees that one draw every epoch and can learn its particular
errors. :class:`ObservationRedraw` rebuilds a scenario under the same spec with another draw
(``draw`` 1, 2, ...), from the raw truth the folder was built from: ``manifest.json`` names that
folder (``raw_dir``, relative to the graph folder) and each source's content hash, which is checked
before anything is read, so a moved or changed raw folder fails with one clear error instead of
training on other data. Draw 0 is the folder's own (the same graph, exactly).

Only the ``noise`` level is redrawn: the radar level is a tracker run per scenario (minutes for
a dataset) and is drawn once per dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mrtgn.dataset.build import graph_from_dense, scenario_seed, source_hash
from mrtgn.dataset.folder import MANIFEST, built_entries, read_manifest
from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.observation import NamedObservation, NoiseObservation, stable_hash
from mrtgn.dataset.sources import Source, source_format
from mrtgn.errors import MrtgnError

FORMAT = "mrtgn"
"""The only source format an observation applies to (simulator truth)."""


def draw_seed(base_seed: int, draw: int) -> int:
    """The per-scenario seed of draw ``draw``: ``base_seed`` (the folder's) for draw 0, else a
    hash of both (32 bits, the range of :func:`mrtgn.dataset.build.scenario_seed`)."""
    return base_seed if draw == 0 else stable_hash(f"{base_seed}/{draw}") & 0xFFFFFFFF


@dataclass(frozen=True)
class ObservationRedraw:
    """Rebuilds the scenarios of one observed graph folder under its observation spec."""

    observation: NamedObservation
    sources: dict[str, Source]  # scenario id -> its raw source, hash-checked

    @classmethod
    def from_folder(cls, graph_dir: str | Path) -> "ObservationRedraw":
        """The redraw of ``graph_dir``; raises :class:`MrtgnError` when it was built from perfect
        states, under the radar level, or when its raw folder is missing or changed."""
        graph_dir = Path(graph_dir)
        manifest = read_manifest(graph_dir)
        path = graph_dir / MANIFEST
        record = manifest.get("observation")
        if record is None:
            raise MrtgnError("built from perfect states: there is no observation to redraw (build-graphs "
                             "--observation)", path=path, field="observation")
        level = record["spec"].get("level", "noise")
        if level != "noise":
            raise MrtgnError(f"the {level!r} level is drawn once per dataset; only 'noise' is redrawn",
                             path=path, field="observation.level")
        if "raw_dir" not in manifest:
            raise MrtgnError("names no raw folder (built before redraws existed): rebuild it with build-graphs",
                             path=path, field="raw_dir")
        observation = NamedObservation(str(record["name"]), NoiseObservation(**record["spec"]))
        raw_dir = (graph_dir / manifest["raw_dir"]).resolve()
        if not raw_dir.is_dir():
            raise MrtgnError(f"raw folder {raw_dir} not found", path=path, field="raw_dir")
        found = {s.scenario_id: s for s in source_format(FORMAT).discover(raw_dir)}
        sources = {}
        for entry in built_entries(graph_dir):
            sid = entry["scenario_id"]
            source = found.get(sid)
            if source is None:
                raise MrtgnError(f"raw file of {sid} not found in {raw_dir}", path=path, field="raw_dir")
            if source_hash(source, FORMAT, observation) != entry["source_hash"]:
                raise MrtgnError(f"raw file {source.path} changed since the folder was built", path=path,
                                 field="source_hash")
            sources[sid] = source
        return cls(observation, sources)

    def scenario(self, scenario_id: str, draw: int) -> ScenarioGraph:
        """Scenario ``scenario_id`` observed with draw ``draw`` (0: the folder's own graph)."""
        source = self.sources[scenario_id]
        read_observed = source_format(FORMAT).read_observed
        assert read_observed is not None
        dense = read_observed(source, self.observation.spec, draw_seed(scenario_seed(source), draw))
        return graph_from_dense(dense, FORMAT)
