"""The evaluate stage: the paper's six ablation rows and our two baselines on the
held-out test routes, pooled MAE/MSE with route-bootstrap intervals.

Trained rows (full, no_color, no_image_encoder) run their own checkpoints on clean
inputs; test-time rows (occluded, sparse, noisy) run the full model's weights on
corrupted inputs, as the paper says. A clean image's embedding comes from the
training stage's embedding cache (encoded once, the encoder is frozen) and is shared by
every row; a corrupted image is always encoded afresh.

Work shared between rows (the predictions are those of each row's own forward pass):
the Occluded-Image row differs from the full row only in the image embedding, and FiLM
acts after the backbone, so it reuses the full row's BEV features (pillars, backbone,
FPN) and runs FiLM and the head alone. Each row is scored on all labelled cells and on
the observed ones (labelled cells holding a point of the clean frame).

    data/eval/predictions/<row>.npy   float16 (n_test, H', W') predictions, test order
    reports/metrics/ablation.json     AblationResults: rows, intervals, settings; no
                                      run-specific facts, so the same config and seed
                                      give the same bytes
    reports/metrics/evaluate.json     per speed and per terrain; this stage's duration (the
                                      report stage gathers every stage's)
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from marstrav.bev_grid import grid_mismatch
from marstrav.config_types import to_typed
from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.embedding_cache import load_embedding_cache, write_embedding_cache
from marstrav.data.shards import INDEX_NAME, ShardedDataset
from marstrav.errors import InputError
from marstrav.evaluation.baselines import ConstantPredictor, GeometricCostmap, predict_batch
from marstrav.evaluation.corruptions import Corruption, apply_corruption
from marstrav.evaluation.metrics import BootstrapConfig, ErrorAccumulator, frame_error_sums, observed_masks
from marstrav.evaluation.results import AblationResults, RowResult
from marstrav.io.files import atomic_path, write_json
from marstrav.layout import Layout
from marstrav.models.checkpoint import load_network_weights
from marstrav.models.variants import variant_config
from marstrav.terrain.roughness import units_differ_in_appearance_only

log = logging.getLogger(__name__)

TRAINED_ROWS = ("full", "no_color", "no_image_encoder")
TEST_TIME_ROWS = ("occluded_image", "sparse_pointcloud", "noisy_inputs")
BASELINES = ("constant", "geometric")


def load_variant(cfg: DictConfig, variant: str):
    """A trained variant's network from its best checkpoint, in eval mode."""
    network = instantiate(variant_config(cfg, variant))
    checkpoint = Layout.from_paths(cfg.paths).best_checkpoint(variant)
    return load_network_weights(network, checkpoint).eval()


def fit_baselines(dataset_dir: Path, grid, plane_ridge_m2: float) -> dict:
    train = ShardedDataset(dataset_dir, split="train")
    return {
        "constant": ConstantPredictor(grid).fit(train),
        "geometric": GeometricCostmap(grid, plane_ridge_m2).fit(train),
    }


class RowAccumulators:
    """Per row: sums by bootstrap unit (all labelled and observed cells), by speed and by terrain."""

    def __init__(self, rows):
        self.by_unit = {r: ErrorAccumulator() for r in rows}
        self.by_unit_observed = {r: ErrorAccumulator() for r in rows}
        self.by_speed = {r: ErrorAccumulator() for r in rows}
        self.by_terrain = {r: ErrorAccumulator() for r in rows}

    def add(self, row: str, predicted, label, mask, observed, metas, unit_key: str) -> None:
        """observed (B, H', W'): cells holding a point of the clean frame."""
        units = [getattr(m, unit_key) for m in metas]
        sums = frame_error_sums(predicted, label, mask)  # once, for all three groupings
        self.by_unit[row].add_frame_sums(sums, units)
        self.by_speed[row].add_frame_sums(sums, [float(m.speed_mps) for m in metas])
        self.by_terrain[row].add_frame_sums(sums, [m.terrain for m in metas])
        self.by_unit_observed[row].add_frame_sums(frame_error_sums(predicted, label, mask & observed), units)


def bev_features(network, points: torch.Tensor, point_valid: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """CostmapNet.forward up to the backbone: the FPN levels (p1..p4) before FiLM."""
    pillars = network.vfe(points, point_valid)
    return network.backbone(network.scatter(pillars, points.shape[0]))


def decode(network, features: tuple[torch.Tensor, ...], image_embedding: torch.Tensor | None) -> torch.Tensor:
    """CostmapNet.forward from the backbone on: FiLM (if any) and the head."""
    if network.film is not None:
        features = network.film(features, image_embedding)
    return network.head(features)


def predict_rows(batch, networks: dict, corruption: Corruption, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Every network row's prediction for one batch (corruptions drawn from `rng` in TEST_TIME_ROWS order)."""
    full = networks["full"]
    points, valid = batch.points, batch.point_valid
    with torch.inference_mode():
        clean = None
        if full.image_encoder is not None:
            clean = batch.image_embedding if batch.image_embedding is not None else full.encode_image(batch.image)
        full_features = bev_features(full, points, valid)
        out = {
            "full": decode(full, full_features, clean),
            "no_color": networks["no_color"](points, valid, image_embedding=clean),
            "no_image_encoder": networks["no_image_encoder"](points, valid),
        }
        for name in TEST_TIME_ROWS:
            row = apply_corruption(name, points, valid, batch.image, rng, corruption)
            embedding = clean
            if row.image_changed and full.image_encoder is not None:
                embedding = full.encode_image(row.image)
            if row.points is points and row.point_valid is valid:  # occluded: same points, same BEV features
                out[name] = decode(full, full_features, embedding)
            else:
                out[name] = full(row.points, row.point_valid, image_embedding=embedding)
    return {k: v.numpy() for k, v in out.items()}


def clean_embeddings(cfg: DictConfig, full, test: ShardedDataset) -> dict | None:
    """The full model's cached clean-image embeddings of the test frames (written if missing)."""
    cache_root = cfg.datamodule.get("embedding_cache_dir")
    if full.image_encoder is None or not cache_root:
        return None
    folder = write_embedding_cache(test.folder, full.image_encoder, cache_root)
    return load_embedding_cache(folder, test)


def set_torch_threads(threads: int | None) -> None:
    """eval.torch_threads: intra-op threads; null leaves torch's default (one per core)."""
    if threads is not None:
        torch.set_num_threads(int(threads))


def run_evaluate_stage(cfg: DictConfig) -> AblationResults:
    started = time.perf_counter()
    dataset_dir = Path(cfg.datamodule.dataset_dir)
    test = ShardedDataset(dataset_dir, split="test")
    if len(test) == 0:
        raise InputError(dataset_dir, "no test frames: the test routes produced no dataset frames")
    set_torch_threads(cfg.eval.torch_threads)
    torch.manual_seed(int(cfg.eval.seed))
    networks = {v: load_variant(cfg, v) for v in TRAINED_ROWS}
    for variant, network in networks.items():
        mismatch = grid_mismatch(network.grid, test.index["bev_grid"])
        if mismatch:
            raise InputError(
                dataset_dir / INDEX_NAME,
                f"{mismatch} (variant {variant}); rebuild the dataset or compose the bev it was trained with",
            )
    baselines = fit_baselines(dataset_dir, test.grid, float(cfg.eval.baselines.geometric.plane_ridge_m2))
    corruption = to_typed(cfg.eval.corruptions, Corruption, "eval.corruptions")
    bootstrap = to_typed(cfg.eval.bootstrap, BootstrapConfig, "eval.bootstrap")
    rows = (*TRAINED_ROWS, *TEST_TIME_ROWS, *BASELINES)
    accumulators = RowAccumulators(rows)
    predictions = {r: np.zeros((len(test), *test.grid.shape), np.float16) for r in rows}
    rng = np.random.default_rng(int(cfg.eval.seed))
    samples = FrameSamples(test, embeddings=clean_embeddings(cfg, networks["full"], test))
    loader = torch.utils.data.DataLoader(
        samples, batch_size=int(cfg.train.batch_size), shuffle=False, collate_fn=collate_frames
    )
    from tqdm import tqdm

    for batch in tqdm(loader, desc="evaluate", unit="batch"):
        index = batch.frame_index.numpy()
        metas = [test[int(i)].meta for i in index]
        out = predict_rows(batch, networks, corruption, rng)
        points, valid = batch.points.numpy(), batch.point_valid.numpy()
        for name, baseline in baselines.items():
            out[name] = predict_batch(baseline, points, valid)
        label, mask = batch.label.numpy(), batch.mask.numpy()
        observed = observed_masks(points, valid, test.grid)  # the clean frame's points, for every row
        for row in rows:
            predictions[row][index] = out[row]
            accumulators.add(row, out[row], label, mask, observed, metas, bootstrap.resample_by)
    layout = Layout.from_paths(cfg.paths)
    save_predictions(layout.eval_predictions, predictions)
    results = AblationResults(
        rows=_row_results(accumulators.by_unit, rows, bootstrap),
        image_encoder_pretrained=bool(networks["full"].image_encoder_pretrained),
        terrain_units_appearance_only=units_differ_in_appearance_only(cfg.get("terrains")),
        bootstrap=bootstrap,
        corruption=OmegaConf.to_container(cfg.eval.corruptions),
        notes=(f"{len(test)} test frames; backbone ResNet-{cfg.model.backbone_depth}",),
        observed_rows=_observed_row_results(accumulators.by_unit_observed, rows, bootstrap),
        image_encoder={} if networks["full"].image_encoder is None else networks["full"].image_encoder.describe(),
    )
    results.to_json(layout.metrics("ablation"))
    groups = {
        row: {"per_speed": _per_key(accumulators.by_speed[row]), "per_terrain": _per_key(accumulators.by_terrain[row])}
        for row in rows
    }
    duration_s = time.perf_counter() - started
    write_json(
        layout.metrics("evaluate"),
        {
            "duration_s": round(duration_s, 2),
            "ms_per_frame": round(1000 * duration_s / len(test), 1),
            "torch_threads": torch.get_num_threads(),
            "test_frames": len(test),
            "groups": groups,
        },
    )
    return results


def _row_results(by_unit: dict[str, ErrorAccumulator], rows, bootstrap: BootstrapConfig) -> dict[str, RowResult]:
    full_sums = by_unit["full"].sums()
    return {r: RowResult.from_error_sums(by_unit[r].sums(), full_sums, bootstrap) for r in rows}


def _observed_row_results(by_unit: dict[str, ErrorAccumulator], rows, bootstrap: BootstrapConfig) -> dict:
    if by_unit["full"].sums().n_cells.sum() == 0:  # no labelled cell holds a point: nothing to score
        log.warning("evaluate: no labelled cell holds an input point; no observed-cell metrics")
        return {}
    return _row_results(by_unit, rows, bootstrap)


def _per_key(accumulator: ErrorAccumulator) -> dict:
    return {
        str(k): {"mae": v.mae, "mse": v.mse, "n_cells": v.n_cells}
        for k, v in sorted(accumulator.sums().per_key().items(), key=lambda kv: str(kv[0]))
    }


def save_predictions(folder: Path, predictions: dict[str, np.ndarray]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for row, values in predictions.items():
        with atomic_path(folder / f"{row}.npy") as tmp:
            with open(tmp, "wb") as handle:
                np.save(handle, values)
