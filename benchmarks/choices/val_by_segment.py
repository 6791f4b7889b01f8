"""Where does a trained variant beat the constant? Validation routes only.

    .venv/bin/python benchmarks/choices/val_by_segment.py [--variant full] [--checkpoint PATH]

Reads params.yaml (the composed config of the run), the dataset and the variant's
best.ckpt. Prints, per terrain and per validation segment, the model's MAE over the
labelled cells, the training mean's (the constant predictor), their ratio and the mean
signed error (prediction minus label: below 0, the model predicts too low); and the
mean label per split, terrain and speed, which shows a speed dependence the network
cannot see. Writes reports/benchmarks/val_by_segment_<variant>.json. The test routes
are never read.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from marstrav.data.shards import ShardedDataset
from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.models.checkpoint import load_network_weights
from marstrav.training import stage
from marstrav.training.module import CostmapModule


def label_means(dataset_dir: Path) -> dict:
    """Mean label and labelled-cell count per (split, terrain, speed), train and val only."""
    sums: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    for split in ("train", "val"):
        frames = ShardedDataset(dataset_dir, split)
        for index in range(len(frames)):
            frame = frames[index]
            values = np.asarray(frame.label)[np.asarray(frame.mask)]
            key = f"{split}/{frame.meta.terrain}/{frame.meta.speed_mps:.2f}mps"
            sums[key][0] += float(values.sum())
            sums[key][1] += int(values.size)
    return {key: {"mean_label": total / n, "cells": n} for key, (total, n) in sorted(sums.items()) if n}


@torch.no_grad()
def errors_by_segment(cfg, checkpoint: Path) -> dict:
    """MAE of the model and of the training mean, and the mean signed error, per group."""
    stage._fix_threads(cfg.train.num_threads)
    network = load_network_weights(stage._network(cfg), checkpoint).eval()
    datamodule = stage._datamodule(cfg, network)
    datamodule.prepare_data()
    datamodule.setup("fit")
    constant = float(datamodule.train_label_mean())
    module = CostmapModule(network, torch.nn.Identity(), optimizer=None)
    frames = ShardedDataset(cfg.paths.dataset, "val")
    sums: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(4))  # |model err|, |const err|, cells, model err
    for batch in datamodule.val_dataloader():
        predicted = module(batch).numpy()
        for row in range(len(batch)):
            meta = frames[int(batch.frame_index[row])].meta
            mask = batch.mask[row].numpy()
            label, guess = batch.label[row].numpy()[mask], predicted[row][mask]
            for key in ("all", meta.terrain, f"{meta.terrain}/{meta.base_route_id}@{meta.speed_mps:.2f}mps"):
                sums[key] += [
                    np.abs(guess - label).sum(),
                    np.abs(constant - label).sum(),
                    mask.sum(),
                    (guess - label).sum(),
                ]
    return {
        "constant": constant,
        "groups": {
            key: {
                "mae": model / n,
                "constant_mae": const / n,
                "ratio": model / const,
                "mean_error": signed / n,
                "cells": int(n),
            }
            for key, (model, const, n, signed) in sorted(sums.items())
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=Path("params.yaml"))
    parser.add_argument("--variant", default="full")
    parser.add_argument("--checkpoint", type=Path, default=None, help="default: the variant's best.ckpt")
    parser.add_argument("--out-dir", type=Path, default=Path("reports/benchmarks"))
    args = parser.parse_args()
    cfg = OmegaConf.load(args.config)
    cfg.variant = args.variant
    checkpoint = args.checkpoint or Layout.from_paths(cfg.paths).best_checkpoint(args.variant)
    result = {
        "variant": args.variant,
        "checkpoint": str(checkpoint),
        **errors_by_segment(cfg, checkpoint),
        "label_means": label_means(Path(cfg.paths.dataset)),
    }
    print(f"validation, {args.variant} ({checkpoint}); constant = training mean {result['constant']:.4f}")
    for key, g in result["groups"].items():
        print(
            f"  {key:34s} cells {g['cells']:6d}  MAE {g['mae']:.4f}  constant {g['constant_mae']:.4f}  "
            f"ratio {g['ratio']:.3f}  mean error {g['mean_error']:+.4f}"
        )
    print("mean label by split / terrain / speed")
    for key, m in result["label_means"].items():
        print(f"  {key:28s} {m['mean_label']:.3f} ({m['cells']} cells)")
    write_json(args.out_dir / f"val_by_segment_{args.variant}.json", result)


if __name__ == "__main__":
    main()
