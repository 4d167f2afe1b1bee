"""Models on the real WindowBatch from the dataset loader (toy graph folder): batched windows
over padded scenario groups equal streaming each scenario one sample at a time."""

import pytest
import torch

from mrtgn.dataset.loader import WindowLoader, stream
from mrtgn.dataset.synthetic import write_toy_dataset
from mrtgn.dataset.pipeline import fit_pipeline
from mrtgn.model import MODELS, ModelConfig, build_model

SMALL = ModelConfig(embed_dim=8, memory_dim=8, message_dim=8, num_heads=2, num_prototypes=4,
                    window=5, behaviour_window=4, team_dim=4)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    return write_toy_dataset(root / "raw", root / "graphs", scenarios=2, seed=2, samples=16)


CASES = [(name, "full") for name in MODELS] + [("mr-tgn", "from-phase-2")]


@pytest.mark.parametrize("name,observe", CASES)
def test_batched_windows_equal_streaming(dataset, name, observe):
    scenarios = list(dataset)
    torch.manual_seed(0)
    model = build_model(name, SMALL).eval()
    norm = fit_pipeline(dataset.split("train"), SMALL.input_features)  # the default feature set
    loader = WindowLoader(scenarios, norm, window=7, batch_size=len(scenarios),
                          observe=observe, shuffle=False)
    batched, state = [], None
    with torch.no_grad():
        for batch in loader:
            b, n = batch.observed.shape[0], batch.observed.shape[2]
            state = model.initial_state(b, n) if batch.reset.all() else state.detach()
            out, state = model(batch, state)
            batched.append((batch, out))
        for k, sc in enumerate(scenarios):
            st = model.initial_state(1, sc.num_agents)
            for t, sample in enumerate(stream(sc, norm, observe)):
                out, st = model(sample, st)
                batch, bout = batched[t // 7]
                obs = sample.observed[0, 0]
                n = sc.num_agents
                assert torch.equal(batch.observed[k, t % 7, :n], obs)
                want = bout.intent_logits[k, t % 7, :n]
                assert torch.allclose(out.intent_logits[0, 0][obs], want[obs], atol=1e-5)
                if out.team_logits is not None:
                    pair = obs[:, None] & obs[None, :]
                    assert torch.allclose(out.team_logits[0, 0][pair], bout.team_logits[k, t % 7, :n, :n][pair],
                                          atol=1e-5)
