"""Re-calibrate copies of trained runs with the current candidate thresholds (no retraining).

    python docs/results/levers/recalibrate.py GRAPHS OUT RUN_DIR...

Each RUN_DIR is copied (without its eval/ folder) to OUT/<parent>/<name>, its calibration.json is
remade on GRAPHS' validation split by ``calibrate_team_decoder`` with the default candidates, and
the top of the sweep is printed. The weights are never touched.
"""

import json
import shutil
import sys
from pathlib import Path

import torch

from mrtgn.model.calibration import candidate_thresholds
from mrtgn.model.run import load_run
from mrtgn.model.runfolder import RunPaths
from mrtgn.model.train import _calibrate  # what training ends with; one writer of calibration.json
from mrtgn.model.trainingdata import load_training_data
from mrtgn.progress import NullProgress


def main(graphs: Path, out: Path, run_dirs: list[Path]) -> None:
    torch.set_num_threads(1)
    for src in run_dirs:
        dst = out / src.parent.name / src.name
        if not dst.exists():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("eval"))
        paths = RunPaths(dst)
        paths.calibration.unlink(missing_ok=True)
        run = load_run(dst)
        cfg = run.config
        data = load_training_data(graphs, cfg.train.observe, cfg.model.input_features)
        beta = float(run.model.team_head.beta.detach())
        print(dst, f"beta {beta:.3f}", "top candidates", candidate_thresholds(run.model)[-12:])
        _calibrate(run.model, paths, data, run.model_name, cfg.model, cfg.train, run.device, NullProgress())
        result = json.loads(paths.calibration.read_text())
        for decoder, rows in result["sweep"].items():
            top = [(r["threshold"], round(r["pair_f1"] or 0.0, 3)) for r in rows if r["threshold"] >= 0.8]
            print(f"  {decoder}: best {result['thresholds'][decoder]}", top)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), [Path(p) for p in sys.argv[3:]])
