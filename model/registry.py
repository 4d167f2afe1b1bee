"""The model registry: name -> encoder class + the switches that model does not have.

``build_model(name, config)`` resolves the config (a baseline's forced switches are written into
it, so ``model.config`` always describes the model that was built) and composes the encoder with
the shared heads. Ablations of MR-TGN are config switches on ``mr-tgn``:
``use_role_memory=False`` (w/o global role memory), ``use_node_memory=False`` (w/o node
memory), ``use_attention=False`` (w/o attention), ``use_team_head=False`` (w/o team head).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mrtgn.dataset.inputs import FEATURE_SETS
from mrtgn.errors import MrtgnError
from mrtgn.model.config import ModelConfig
from mrtgn.model.encoders import (
    AttentionLSTMEncoder,
    DySATEncoder,
    Encoder,
    GATEncoder,
    GNNBiLSTMEncoder,
    STGCNEncoder,
    TGNEncoder,
)
from mrtgn.model.network import TeamIntentModel

NODE_DIM = 10
EDGE_DIM = 11
NUM_INTENTS = 5

_NO_TGN = {"use_role_memory": False, "use_node_memory": False}


@dataclass(frozen=True)
class ModelSpec:
    """How to build one registered model."""

    encoder: type[Encoder]
    forced: dict[str, Any] = field(default_factory=dict)
    """Config fields this model fixes (switches it does not have)."""
    description: str = ""


MODELS: dict[str, ModelSpec] = {
    "mr-tgn": ModelSpec(TGNEncoder, {}, "TGN encoder + global meta-role module (the paper's model)"),
    "tgn": ModelSpec(TGNEncoder, {"use_role_memory": False}, "MR-TGN without the role module"),
    "gat": ModelSpec(GATEncoder, _NO_TGN, "per-sample graph attention"),
    "attn-lstm": ModelSpec(AttentionLSTMEncoder, {**_NO_TGN, "use_attention": False, "use_team_head": False},
                           "per-agent LSTM + temporal attention; intent only"),
    "gnn-bilstm": ModelSpec(GNNBiLSTMEncoder, {**_NO_TGN, "use_attention": False},
                            "graph layer per sample + BiLSTM over the past window"),
    "stgcn": ModelSpec(STGCNEncoder, {**_NO_TGN, "use_attention": False},
                       "graph convolution + causal temporal convolution"),
    "dysat": ModelSpec(DySATEncoder, _NO_TGN, "structural attention + causal temporal self-attention"),
}


def resolve_config(name: str, config: ModelConfig | None = None) -> ModelConfig:
    """The config ``name`` is built with: ``config`` (or the defaults) with the forced switches."""
    if name not in MODELS:
        raise MrtgnError(f"unknown model {name!r} (known: {', '.join(MODELS)})", field="model")
    config = config or ModelConfig()
    return config.replace(**MODELS[name].forced) if MODELS[name].forced else config


def build_model(name: str, config: ModelConfig | None = None, node_dim: int | None = None,
                edge_dim: int | None = None, num_intents: int = NUM_INTENTS) -> TeamIntentModel:
    """Build registered model ``name`` (see ``MODELS``); the input widths default to those of
    ``config.input_features``."""
    config = resolve_config(name, config)
    features = FEATURE_SETS[config.input_features]
    node_dim = features.node_dim if node_dim is None else node_dim
    edge_dim = features.edge_dim if edge_dim is None else edge_dim
    encoder = MODELS[name].encoder(config, node_dim, edge_dim)
    return TeamIntentModel(name, config, encoder, node_dim, num_intents, edge_dim)
