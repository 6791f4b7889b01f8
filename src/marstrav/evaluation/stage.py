"""The evaluate stage: the paper's six ablation rows and our two baselines on the
held-out test routes, pooled MAE/MSE with route-bootstrap intervals.

Trained rows (full, no_color, no_image_encoder) run their own checkpoints on clean
inputs; test-time rows (occluded, sparse, noisy) run the full model's weights on
corrupted inputs, as the paper says. A clean image's embedding comes from the
training stage's embedding cache (encoded once, the encoder is frozen) and is shared by
every row; a corrupted image is always encoded afresh.

    data/eval/predictions/<row>.npy   float16 (n_test, H', W') predictions, test order
    reports/metrics/ablation.json     AblationResults: rows, intervals, settings
    reports/metrics/evaluate.json     per speed and per terrain, and the duration
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.embedding_cache import load_embedding_cache, write_embedding_cache
from marstrav.data.shards import ShardedDataset
from marstrav.errors import InputError
from marstrav.evaluation.baselines import ConstantPredictor, GeometricCostmap, predict_batch
from marstrav.evaluation.corruptions import Corruption, apply_corruption
from marstrav.evaluation.metrics import BootstrapConfig, ErrorAccumulator
from marstrav.io.files import atomic_path, write_json
from marstrav.reporting.tables import AblationResults, RowResult
from marstrav.training import load_network_weights

log = logging.getLogger(__name__)

TRAINED_ROWS = ("full", "no_color", "no_image_encoder")
TEST_TIME_ROWS = ("occluded_image", "sparse_pointcloud", "noisy_inputs")
BASELINES = ("constant", "geometric")


def load_variant(cfg: DictConfig, variant: str):
    """A trained variant's network from its best checkpoint, in eval mode."""
    network = instantiate(cfg.models[variant])
    checkpoint = Path(cfg.train.models_dir) / variant / "checkpoints" / "best.ckpt"
    return load_network_weights(network, checkpoint).eval()


def fit_baselines(dataset_dir: Path, grid, plane_ridge_m2: float) -> dict:
    train = ShardedDataset(dataset_dir, split="train")
    return {"constant": ConstantPredictor(grid).fit(train),
            "geometric": GeometricCostmap(grid, plane_ridge_m2).fit(train)}


class RowAccumulators:
    """Per row: sums by bootstrap unit, by speed and by terrain."""

    def __init__(self, rows):
        self.by_unit = {r: ErrorAccumulator() for r in rows}
        self.by_speed = {r: ErrorAccumulator() for r in rows}
        self.by_terrain = {r: ErrorAccumulator() for r in rows}

    def add(self, row: str, predicted, label, mask, metas, unit_key: str) -> None:
        self.by_unit[row].add(predicted, label, mask, [getattr(m, unit_key) for m in metas])
        self.by_speed[row].add(predicted, label, mask, [float(m.speed_mps) for m in metas])
        self.by_terrain[row].add(predicted, label, mask, [m.terrain for m in metas])


@torch.no_grad()
def predict_rows(batch, networks: dict, corruption: Corruption, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Every network row's prediction for one batch."""
    full = networks["full"]
    clean = None
    if full.image_encoder is not None:
        clean = batch.image_embedding if batch.image_embedding is not None else full.encode_image(batch.image)
    out = {"full": full(batch.points, batch.point_valid, image_embedding=clean),
           "no_color": networks["no_color"](batch.points, batch.point_valid, image_embedding=clean),
           "no_image_encoder": networks["no_image_encoder"](batch.points, batch.point_valid)}
    for name in TEST_TIME_ROWS:
        inputs = apply_corruption(name, batch.points, batch.point_valid, batch.image, rng, corruption)
        if inputs.image_changed:
            out[name] = full(inputs.points, inputs.point_valid, image=inputs.image)
        else:
            out[name] = full(inputs.points, inputs.point_valid, image_embedding=clean)
    return {k: v.numpy() for k, v in out.items()}


def clean_embeddings(cfg: DictConfig, full, test: ShardedDataset) -> dict | None:
    """The full model's cached clean-image embeddings of the test frames (written if missing)."""
    cache_root = cfg.datamodule.get("embedding_cache_dir")
    if full.image_encoder is None or not cache_root:
        return None
    folder = write_embedding_cache(test.folder, full.image_encoder, cache_root)
    return load_embedding_cache(folder, test)


def _stage_durations(reports_dir: Path) -> dict[str, float]:
    durations = {}
    for path in sorted((reports_dir / "metrics").glob("*.json")):
        value = json.loads(path.read_text()).get("duration_s")
        if isinstance(value, (int, float)) and path.stem not in ("ablation", "evaluate"):
            durations[path.stem] = float(value)
    return durations


def run_evaluate_stage(cfg: DictConfig) -> AblationResults:
    started = time.perf_counter()
    dataset_dir = Path(cfg.datamodule.dataset_dir)
    test = ShardedDataset(dataset_dir, split="test")
    if len(test) == 0:
        raise InputError(dataset_dir, "no test frames: the test routes produced no dataset frames")
    torch.manual_seed(int(cfg.eval.seed))
    networks = {v: load_variant(cfg, v) for v in TRAINED_ROWS}
    baselines = fit_baselines(dataset_dir, test.grid, float(cfg.eval.baselines.geometric.plane_ridge_m2))
    corruption = Corruption.from_mapping(cfg.eval.corruptions)
    bootstrap = BootstrapConfig.from_mapping(cfg.eval.bootstrap)
    rows = (*TRAINED_ROWS, *TEST_TIME_ROWS, *BASELINES)
    accumulators = RowAccumulators(rows)
    predictions = {r: np.zeros((len(test), *test.grid.shape), np.float16) for r in rows}
    rng = np.random.default_rng(int(cfg.eval.seed))
    samples = FrameSamples(test, embeddings=clean_embeddings(cfg, networks["full"], test))
    loader = torch.utils.data.DataLoader(samples, batch_size=int(cfg.train.batch_size),
                                         shuffle=False, collate_fn=collate_frames)
    from tqdm import tqdm

    for batch in tqdm(loader, desc="evaluate", unit="batch"):
        index = batch.frame_index.numpy()
        metas = [test[int(i)].meta for i in index]
        out = predict_rows(batch, networks, corruption, rng)
        points, valid = batch.points.numpy(), batch.point_valid.numpy()
        for name, baseline in baselines.items():
            out[name] = predict_batch(baseline, points, valid)
        label, mask = batch.label.numpy(), batch.mask.numpy()
        for row in rows:
            predictions[row][index] = out[row]
            accumulators.add(row, out[row], label, mask, metas, bootstrap.resample_by)
    save_predictions(Path(cfg.paths.data) / "eval" / "predictions", predictions)
    full_sums = accumulators.by_unit["full"].sums()
    results = AblationResults(
        rows={r: RowResult.from_error_sums(accumulators.by_unit[r].sums(), full_sums, bootstrap) for r in rows},
        image_encoder_pretrained=bool(networks["full"].image_encoder_pretrained),
        bootstrap=bootstrap, corruption=OmegaConf.to_container(cfg.eval.corruptions),
        stage_durations_s=_stage_durations(Path(cfg.paths.reports)),
        notes=(f"{len(test)} test frames; backbone ResNet-{cfg.models.full.backbone_depth}",))
    results.to_json(Path(cfg.paths.reports) / "metrics" / "ablation.json")
    groups = {row: {"per_speed": _per_key(accumulators.by_speed[row]),
                    "per_terrain": _per_key(accumulators.by_terrain[row])} for row in rows}
    write_json(Path(cfg.paths.reports) / "metrics" / "evaluate.json",
               {"duration_s": round(time.perf_counter() - started, 2), "test_frames": len(test), "groups": groups})
    return results


def _per_key(accumulator: ErrorAccumulator) -> dict:
    return {str(k): {"mae": v.mae, "mse": v.mse, "n_cells": v.n_cells}
            for k, v in sorted(accumulator.sums().per_key().items(), key=lambda kv: str(kv[0]))}


def save_predictions(folder: Path, predictions: dict[str, np.ndarray]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for row, values in predictions.items():
        with atomic_path(folder / f"{row}.npy") as tmp:
            with open(tmp, "wb") as handle:
                np.save(handle, values)
