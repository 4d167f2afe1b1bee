"""Model stage: MR-TGN, TGN and the paper's baselines on shared team / intent heads."""

from mrtgn.model.config import ModelConfig
from mrtgn.model.network import ModelOutput, TeamIntentModel
from mrtgn.model.registry import MODELS, build_model, resolve_config
from mrtgn.model.state import RecurrentState

__all__ = ["MODELS", "ModelConfig", "ModelOutput", "RecurrentState", "TeamIntentModel", "build_model",
           "resolve_config"]
