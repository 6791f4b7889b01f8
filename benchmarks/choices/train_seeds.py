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

import yaml

from marstrav.io.files import write_json
from marstrav.layout import Layout

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = Layout.from_paths(yaml.safe_load((ROOT / "params.yaml").read_text())["paths"])  # relative to a checkout
HYDRA = ["-cd", ".", "-cn", "params", "hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=stdout"]
LINKED = ("terrain", "bags", "odometry", "labels", "dataset", "cache", "encoders")
VARIANTS = ("full", "no_color", "no_image_encoder")


def workspace(seed: int, variant: str) -> Path:
    """data/seed_sweep/seed<N>: params.yaml, linked data, the other variants' models."""
    home = ROOT / LAYOUT.data / "seed_sweep" / f"seed{seed}"
    if home.exists():
        shutil.rmtree(home)
    (home / LAYOUT.models).mkdir(parents=True)
    (home / LAYOUT.figures).mkdir(parents=True)
    shutil.copy(ROOT / "params.yaml", home / "params.yaml")
    for name in LINKED:
        (home / getattr(LAYOUT, name)).symlink_to(ROOT / getattr(LAYOUT, name))
    for other in VARIANTS:
        if other != variant:
            (home / LAYOUT.model_dir(other)).symlink_to(ROOT / LAYOUT.model_dir(other))
    shutil.copytree(ROOT / LAYOUT.metrics_dir, home / LAYOUT.metrics_dir)
    return home


def stage(home: Path, script: str, *overrides: str) -> None:
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{home / 'mlflow.db'}"}
    subprocess.run(
        [sys.executable, str(ROOT / "pipelines" / script), *HYDRA, *overrides], cwd=home, env=env, check=True
    )


def summary(home: Path, variant: str) -> dict:
    rows = json.loads((home / LAYOUT.metrics("ablation")).read_text())["rows"]
    train = json.loads((home / LAYOUT.metrics(f"train_{variant}")).read_text())
    mae = rows[variant]["mae"]
    return {
        "mae": mae,
        "to_constant": mae / rows["constant"]["mae"],
        "best_val_mae": train["best_val_mae"],
        "best_step": train["best_step"],
        **{
            f"{base}_minus_{variant}": {
                "delta_mae": rows[base]["mae"] - mae,
                "delta_mae_ci": rows[base]["delta_mae_ci"] if variant == "full" else None,
            }
            for base in ("constant", "geometric")
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--variant", default="full", choices=VARIANTS)
    args = parser.parse_args()
    if not (ROOT / LAYOUT.metrics("ablation")).is_file():
        sys.exit(f"{ROOT / LAYOUT.metrics('ablation')}: no finished run here; run `make repro` first")
    own_seed = yaml.safe_load((ROOT / "params.yaml").read_text())["train"]["seed"]
    results = {str(own_seed): summary(ROOT, args.variant)}
    for seed in args.seeds:
        home = workspace(seed, args.variant)
        stage(home, "train.py", f"variant={args.variant}", f"train.seed={seed}", f"datamodule.seed={seed}")
        stage(home, "evaluate.py")
        results[str(seed)] = summary(home, args.variant)
        print(seed, json.dumps(results[str(seed)]), flush=True)
    out = ROOT / LAYOUT.benchmark(f"train_seeds_{args.variant}.json")
    write_json(out, {"variant": args.variant, "seeds": results})
    print(out)


if __name__ == "__main__":
    main()
