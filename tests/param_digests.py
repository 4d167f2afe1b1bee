"""Parameter-order digests of every registered model: state_dict key order and a hash of all
initial weights for a fixed seed (the guard that splitting ``parts`` keeps the init RNG draws).

``python -m mrtgn.tests.param_digests > tests/data/param_digests.json`` regenerates the file;
``tests/test_model_param_digests.py`` compares against it.
"""

from __future__ import annotations

import hashlib
import json

import torch

from mrtgn.model.config import ModelConfig
from mrtgn.model.registry import MODELS, build_model

SEED = 1234

CONFIGS: dict[str, dict] = {
    "default": {},
    "paper-letter": {"input_features": "paper", "team_head_hidden": 0, "team_edge_hidden": 0,
                     "team_grad_scale": 1.0, "role_loss_weight": 0.0},
    "fuse-sum-dot-bilinear": {"fuse": "sum", "role_similarity": "dot", "team_score": "bilinear"},
    "fuse-gate": {"fuse": "gate"},
    "no-attention-no-memory": {"use_attention": False, "use_node_memory": False},
    "no-team-head": {"use_team_head": False},
}


def digest(name: str, changes: dict) -> dict:
    torch.manual_seed(SEED)
    model = build_model(name, ModelConfig().replace(**changes))
    sha = hashlib.sha256()
    keys = []
    for key, value in model.state_dict().items():
        keys.append(key)
        sha.update(key.encode())
        sha.update(str(tuple(value.shape)).encode())
        sha.update(value.detach().cpu().contiguous().numpy().tobytes())
    return {"keys": keys, "sha256": sha.hexdigest()}


def all_digests() -> dict:
    return {f"{name}/{label}": digest(name, changes) for name in MODELS for label, changes in CONFIGS.items()}


if __name__ == "__main__":
    print(json.dumps({"seed": SEED, "torch": torch.__version__.split("+")[0], "models": all_digests()}, indent=1))
