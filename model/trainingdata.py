"""The training input of a run: a graph folder loaded, checked and split, its input pipeline
fitted on the training split, each scenario's model inputs computed once, and the fingerprint.

The fingerprint (feature names and dims, intent names, a hash of the pipeline's statistics) is
recorded in ``run.json``; a run resumes, and a checkpoint loads, only against the same one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrtgn.dataset.features import EDGE_FEATURE_NAMES, NODE_FEATURE_NAMES
from mrtgn.dataset.folder import GraphDataset, load_graphs
from mrtgn.dataset.graphs import ScenarioGraph
from mrtgn.dataset.pipeline import InputPipeline, ScenarioInputs, fit_pipeline, scenario_inputs
from mrtgn.dataset.protocols import observation_mask
from mrtgn.errors import MrtgnError
from mrtgn.io import spec_hash
from mrtgn.labels import INTENT_NAMES


@dataclass(frozen=True)
class TrainingData:
    """A loaded graph folder, split for training, with the run's input pipeline and fingerprint.

    ``train_inputs`` / ``val_inputs``: the model inputs of every scenario of the split under
    ``observe``, computed once per run (the loaders slice their windows from them); the graph
    folder stays their source (:meth:`recompute_inputs`).
    """

    dataset: GraphDataset
    train: list[ScenarioGraph]
    val: list[ScenarioGraph]
    pipeline: InputPipeline
    fingerprint: dict[str, Any]
    observe: str
    train_inputs: list[ScenarioInputs]
    val_inputs: list[ScenarioInputs]

    def recompute_inputs(self, split: str, index: int, scenario: ScenarioGraph | None = None) -> None:
        """Recompute the inputs of scenario ``index`` of ``split`` (``train`` | ``val``) from
        ``scenario`` (default: the graph folder's), e.g. after a new observation-noise draw."""
        graphs, inputs = (self.train, self.train_inputs) if split == "train" else (self.val, self.val_inputs)
        inputs[index] = scenario_inputs(graphs[index] if scenario is None else scenario, self.pipeline, self.observe)


def dataset_fingerprint(pipeline: InputPipeline) -> dict[str, Any]:
    """What a trained model depends on in its input: feature names and dims (of the feature set
    the model sees), intent names and the statistics (hashed). Two graph folders with the same
    fingerprint feed a model identically."""
    fs = pipeline.feature_set
    fingerprint = {
        "node_features": list(fs.node_names),
        "edge_features": list(fs.edge_names),
        "node_dim": fs.node_dim,
        "edge_dim": fs.edge_dim,
        "intent_names": list(INTENT_NAMES),
        "normalization_hash": spec_hash(pipeline.to_json()),
    }
    if not fs.identity:  # computed from the stored features (paper runs keep their fingerprint)
        fingerprint["input_features"] = fs.name
        fingerprint["stored_node_features"] = list(NODE_FEATURE_NAMES)
        fingerprint["stored_edge_features"] = list(EDGE_FEATURE_NAMES)
    return fingerprint


def load_training_data(graph_dir: str | Path, observe: str, features: str = "paper") -> TrainingData:
    """Load a graph folder for training; empty splits or foreign feature sets raise MrtgnError.

    ``features``: the model's feature set; its pipeline is fitted here on the training split
    (deterministic; kept in the run folder), and every train and val scenario's inputs computed.
    """
    graph_dir = Path(graph_dir)
    if not graph_dir.is_dir():
        raise MrtgnError("graph folder not found", path=graph_dir)
    dataset = load_graphs(graph_dir)
    for sc in dataset:
        if tuple(sc.node_feature_names) != NODE_FEATURE_NAMES:
            raise MrtgnError(f"node features {list(sc.node_feature_names)} differ from {list(NODE_FEATURE_NAMES)}",
                             path=sc.path, field="node_feature_names")
        if tuple(sc.edge_feature_names) != EDGE_FEATURE_NAMES:
            raise MrtgnError(f"edge features {list(sc.edge_feature_names)} differ from {list(EDGE_FEATURE_NAMES)}",
                             path=sc.path, field="edge_feature_names")
    train, val = dataset.split("train"), dataset.split("val")
    for name, split in (("train", train), ("val", val)):
        if not split:
            raise MrtgnError(f"the {name} split has no built scenario", path=graph_dir / "splits.json", field=name)
    if observe != "full":
        for sc in train + val:
            observation_mask(sc, observe)  # raises for a source the protocol does not apply to
    pipeline = fit_pipeline(train, features)
    return TrainingData(dataset, train, val, pipeline, dataset_fingerprint(pipeline), observe,
                        [scenario_inputs(sc, pipeline, observe) for sc in train],
                        [scenario_inputs(sc, pipeline, observe) for sc in val])
