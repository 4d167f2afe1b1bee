"""Model stage: MR-TGN, TGN and the paper's baselines on shared team / intent heads."""

from mrtgn.model.config import ModelConfig
from mrtgn.model.network import ModelOutput, TeamIntentModel
from mrtgn.model.registry import MODELS, build_model, resolve_config
from mrtgn.model.state import RecurrentState

__all__ = ["MODELS", "ModelConfig", "ModelOutput", "RecurrentState", "TeamIntentModel", "build_model",
           "resolve_config"]

# --- training, runs, streaming prediction (model/train.py, run.py, predictor.py) ---
from mrtgn.model.predictor import AgentIntent, Predictor, PredictorOutput
from mrtgn.model.run import Run, RunConfig, ScenarioPredictions, default_run, load_run
from mrtgn.model.seeding import seed_everything
from mrtgn.model.train import TrainResult
from mrtgn.model.trainconfig import TrainConfig

__all__ += ["AgentIntent", "Predictor", "PredictorOutput", "Run", "RunConfig", "ScenarioPredictions",
            "TrainConfig", "TrainResult", "default_run", "load_run", "seed_everything"]
# (the training function stays mrtgn.model.train.train: exporting it here would shadow the module)
