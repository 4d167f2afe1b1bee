"""Probe: each agent's intent read from its hard predicted team (``decode``, the paper's sequential
decoder) against the soft pool the intent head is trained on (``out.intent_logits``), for the
same checkpoints in one pass over GRAPHS' validation split (windows of 8 scenarios, full history).

    python docs/results/levers/intent_readout.py GRAPHS RUN_DIR...

Prints IP overall and per phase (0 = NM) for both read-outs; no weights change."""
import sys
from pathlib import Path
import numpy as np, torch
from mrtgn.model.run import load_run
from mrtgn.model.trainingdata import load_training_data
from mrtgn.dataset.loader import WindowLoader
from mrtgn.model.windows import carried_windows
torch.set_num_threads(1)
graphs = Path(sys.argv[1])
for run_dir in sys.argv[2:]:
    run = load_run(run_dir); cfg = run.config
    data = load_training_data(graphs, cfg.train.observe, cfg.model.input_features)
    loader = WindowLoader(data.val, data.normalization, window=cfg.model.window, batch_size=8, observe="full", shuffle=False)
    acc = {k: np.zeros((5, 2)) for k in ("hard", "soft")}
    with torch.no_grad():
        for batch, out in carried_windows(run.model, loader):
            obs = batch.observed & batch.valid_time[..., None]
            _, hard, _ = run.model.decode(out, obs)
            soft = out.intent_logits.argmax(-1)
            lab = obs & (batch.intent >= 0)
            for name, pred in (("hard", hard), ("soft", soft)):
                ok = (pred == batch.intent) & lab
                for ph in range(4):
                    m = lab & (batch.phase == ph)
                    acc[name][ph] += [int((ok & m).sum()), int(m.sum())]
                acc[name][4] += [int(ok.sum()), int(lab.sum())]
    print(run_dir, graphs.name, "threshold", run.model.config.team_threshold,
          " | ".join(f"{k}: IP {100*a[4,0]/a[4,1]:.2f} " + " ".join(f"ph{p} {100*a[p,0]/max(a[p,1],1):.1f}" for p in (1, 2, 3, 0))
                     for k, a in acc.items()), flush=True)
