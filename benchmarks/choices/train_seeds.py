"""How much of the table is the training draw? Retrain one variant at other seeds, re-evaluate.

    .venv/bin/python benchmarks/choices/train_seeds.py --seeds 1 2 [--variant full]

Run it in a checkout where `make repro` has finished. For each seed it builds a scratch
workspace under data/seed_sweep/seed<N>/ whose data folders link to this checkout's
(bags, labels, dataset, encoder cache: nothing upstream is recomputed), trains the
variant with `train.seed` and `datamodule.seed` set to N (initial weights, augmentation
draws and batch order all change; the budget in steps stays), then runs the evaluate
stage there against the other variants' checkpoints of this checkout. Writes
reports/benchmarks/train_seeds_<variant>.json: per seed, the variant's test MAE, its
ratio to the constant's, the paired intervals of (baseline - variant) and its best
validation MAE; the checkout's own seed (train.seed) is read from its reports. About 15 minutes per
seed for the full model on 2 cores. It reads the test routes' results and must not be
used to choose settings: it measures how far one draw of training moves the table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from marstrav.io.files import write_json

ROOT = Path(__file__).resolve().parents[2]
HYDRA = ["-cd", ".", "-cn", "params", "hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=stdout"]
LINKED = ("terrain", "bags", "odometry", "labels", "dataset", "cache", "encoders")
VARIANTS = ("full", "no_color", "no_image_encoder")


def workspace(seed: int, variant: str) -> Path:
    """data/seed_sweep/seed<N>: params.yaml, linked data, the other variants' models."""
    home = ROOT / "data" / "seed_sweep" / f"seed{seed}"
    if home.exists():
        shutil.rmtree(home)
    (home / "data" / "models").mkdir(parents=True)
    (home / "reports" / "figures").mkdir(parents=True)
    shutil.copy(ROOT / "params.yaml", home / "params.yaml")
    for name in LINKED:
        (home / "data" / name).symlink_to(ROOT / "data" / name)
    for other in VARIANTS:
        if other != variant:
            (home / "data" / "models" / other).symlink_to(ROOT / "data" / "models" / other)
    shutil.copytree(ROOT / "reports" / "metrics", home / "reports" / "metrics")
    return home


def stage(home: Path, script: str, *overrides: str) -> None:
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{home / 'mlflow.db'}"}
    subprocess.run([sys.executable, str(ROOT / "pipelines" / script), *HYDRA, *overrides], cwd=home, env=env,
                   check=True)


def summary(reports: Path, variant: str) -> dict:
    rows = json.loads((reports / "metrics" / "ablation.json").read_text())["rows"]
    train = json.loads((reports / "metrics" / f"train_{variant}.json").read_text())
    mae = rows[variant]["mae"]
    return {"mae": mae, "to_constant": mae / rows["constant"]["mae"],
            "best_val_mae": train["best_val_mae"], "best_step": train["best_step"],
            **{f"{base}_minus_{variant}": {"delta_mae": rows[base]["mae"] - mae,
                                           "delta_mae_ci": rows[base]["delta_mae_ci"] if variant == "full" else None}
               for base in ("constant", "geometric")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--variant", default="full", choices=VARIANTS)
    args = parser.parse_args()
    if not (ROOT / "reports" / "metrics" / "ablation.json").is_file():
        sys.exit(f"{ROOT / 'reports/metrics/ablation.json'}: no finished run here; run `make repro` first")
    import yaml

    own_seed = yaml.safe_load((ROOT / "params.yaml").read_text())["train"]["seed"]
    results = {str(own_seed): summary(ROOT / "reports", args.variant)}
    for seed in args.seeds:
        home = workspace(seed, args.variant)
        stage(home, "train.py", f"variant={args.variant}", f"train.seed={seed}", f"datamodule.seed={seed}")
        stage(home, "evaluate.py")
        results[str(seed)] = summary(home / "reports", args.variant)
        print(seed, json.dumps(results[str(seed)]), flush=True)
    out = ROOT / "reports" / "benchmarks" / f"train_seeds_{args.variant}.json"
    write_json(out, {"variant": args.variant, "seeds": results})
    print(out)


if __name__ == "__main__":
    main()
