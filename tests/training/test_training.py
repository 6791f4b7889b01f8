"""train(cfg) on the synthetic dataset: learning, determinism, resume, MLflow, bad input."""

import json
import re

import mlflow
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback

from marstrav.data.datamodule import CostmapBatch, FrameSamples, collate_frames
from marstrav.data.shards import ShardedDataset, make_synthetic_dataset
from marstrav.errors import InputError
from marstrav.training import (CostmapModule, PooledCellError, _resume_point, _run_fingerprint,
                               load_network_weights, train)


class SimulatedCrash(Exception):
    pass


class CrashAt(Callback):
    """Dies at the start of the batch after `step` optimizer steps."""

    def __init__(self, step):
        self.step = step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.global_step == self.step:
            raise SimulatedCrash(f"killed at step {self.step}")


def weights(root, variant="full"):
    return torch.load(root / f"data/models/{variant}/checkpoints/last.ckpt", weights_only=True)["state_dict"]


def assert_same_weights(a, b):
    assert a.keys() == b.keys()
    different = [k for k in a if not torch.equal(a[k], b[k])]
    assert not different, f"{len(different)} tensors differ, e.g. {different[:3]}"


@pytest.fixture(scope="module")
def reference(tmp_path_factory, synthetic_dataset, training_config):
    """One uninterrupted run of the full variant: 2 epochs of 2 steps (14 frames, batch 7), augmented."""
    root = tmp_path_factory.mktemp("reference")
    cfg = training_config(root, synthetic_dataset)
    return root, cfg, train(cfg)


def test_two_runs_with_one_seed_give_identical_weights(reference, synthetic_dataset, tmp_path, training_config):
    root, _, metrics = reference
    again = train(training_config(tmp_path, synthetic_dataset))
    assert again["val/mae"] == metrics["val/mae"]
    assert not torch.are_deterministic_algorithms_enabled()  # train() hands torch's flags back
    assert_same_weights(weights(root), weights(tmp_path))


def test_run_killed_mid_epoch_resumes_to_the_same_weights(reference, synthetic_dataset, tmp_path, training_config):
    root, _, _ = reference
    cfg = training_config(tmp_path, synthetic_dataset)
    with pytest.raises(SimulatedCrash):
        train(cfg, extra_callbacks=[CrashAt(3)])  # mid-epoch 1, after its first batch (saved at step 3)
    checkpoint = torch.load(tmp_path / "data/models/full/checkpoints/last.ckpt", weights_only=True)
    assert checkpoint["global_step"] == 3 and checkpoint["epoch"] == 1
    assert checkpoint["loops"]["fit_loop"]["state_dict"]["combined_loader"] == [{"epoch": 1, "batches_done": 1}]
    run_id = json.loads((tmp_path / "data/models/full/checkpoints/run.json").read_text())["mlflow_run_id"]

    resumed = train(cfg)
    assert resumed["global_step"] == 4 and resumed["mlflow_run_id"] == run_id  # one MLflow run
    assert_same_weights(weights(root), weights(tmp_path))


def test_checkpoints_of_another_config_are_not_resumed(tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    (folder / "last.ckpt").write_bytes(b"weights")
    (folder / "run.json").write_text(json.dumps({"fingerprint": "abc", "mlflow_run_id": "r1"}))
    assert _resume_point(folder, "abc") == (str(folder / "last.ckpt"), "r1")
    assert _resume_point(folder, "changed") == (None, None)
    assert not folder.exists()  # stale checkpoints are cleared, not mixed with new ones


def test_fingerprint_ignores_the_budget_but_not_the_recipe(reference, synthetic_dataset, training_config):
    root, cfg, _ = reference
    datamodule = instantiate(cfg.datamodule)
    base = _run_fingerprint(cfg, datamodule)
    longer = training_config(root, synthetic_dataset, "train.max_epochs=9", "train.max_time_s=60")
    assert _run_fingerprint(longer, datamodule) == base
    for change in ("train.optimizer.lr=0.01", "train.augment.rotation_max_deg=3", "loss.delta=0.2",
                   "models.full.head_channels=8"):
        assert _run_fingerprint(training_config(root, synthetic_dataset, change), datamodule) != base, change


def test_mlflow_run_holds_params_curves_tags_and_artifacts(reference, synthetic_dataset):
    root, cfg, metrics = reference
    client = mlflow.tracking.MlflowClient(cfg.tracking.uri)
    run = client.get_run(metrics["mlflow_run_id"])
    assert run.info.run_name == "full" and run.info.status == "FINISHED"
    assert run.data.params["train.optimizer.lr"] == "0.0001"
    assert run.data.params["models.full.backbone_depth"] == "18"
    tags = run.data.tags
    assert tags["marstrav.stage"] == "train" and tags["variant"] == "full"
    assert tags["git_commit"] == tags["mlflow.source.git.commit"]
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", tags["git_commit"])
    assert tags["image_encoder_pretrained"] == "false"
    assert tags["input_data_hash"] == ShardedDataset(synthetic_dataset).fingerprint()
    history = client.get_metric_history(run.info.run_id, "val/mae")
    assert len(history) == 2  # once per epoch
    assert history[-1].value == pytest.approx(metrics["val/mae"])
    artifacts = {a.path for folder in ("", "checkpoints", "figures", "curves")
                 for a in client.list_artifacts(run.info.run_id, folder)}
    assert {"config.yaml", "checkpoints/best.ckpt", "figures/train_costmaps_full.png",
            "curves/curves.csv", "curves/curves.json"} <= artifacts
    curves = json.loads((root / "data/models/full/curves.json").read_text())
    assert [row["epoch"] for row in curves] == [0, 1]
    assert curves[-1]["val_mae"] == pytest.approx(metrics["val/mae"])
    assert json.loads((root / "reports/metrics/train_full.json").read_text())["global_step"] == 4


def test_checkpoints_leave_out_the_frozen_encoder_and_reload(reference, synthetic_dataset, training_config):
    root, cfg, metrics = reference
    state = torch.load(metrics["best_checkpoint"], weights_only=True)
    assert not [k for k in state["state_dict"] if k.startswith("network.image_encoder.")]
    network = load_network_weights(instantiate(cfg.models.full), metrics["best_checkpoint"])
    assert torch.equal(network.head.reduce.weight, state["state_dict"]["network.head.reduce.weight"])
    other = instantiate(training_config(root, synthetic_dataset, "models.full.image_encoder.seed=1").models.full)
    with pytest.raises(ValueError, match="another image encoder"):
        load_network_weights(other, metrics["best_checkpoint"])


def test_training_lowers_val_mae_below_the_constant_predictor(tmp_path, training_config):
    # 72 train frames in batches of 16 (BatchNorm statistics settle), 40 steps: enough
    # distinct frames to generalise rather than memorise.
    dataset = make_synthetic_dataset(tmp_path / "dataset", n_frames=120, seed=1)
    cfg = training_config(tmp_path, dataset, "train.max_epochs=10", "train.patience_epochs=10",
                          "train.batch_size=16", "train.optimizer.lr=5e-4", "datamodule.augment=null",
                          "train.checkpoint_every_n_steps=1000", variant="no_image_encoder")
    metrics = train(cfg)
    train_frames, val_frames = ShardedDataset(dataset, "train"), ShardedDataset(dataset, "val")
    train_cost = np.concatenate([f.label[f.mask] for f in train_frames])
    val_cost = np.concatenate([f.label[f.mask] for f in val_frames])
    # The best constant under MAE is the median; the mean is the brief's baseline.
    constant_mae = min(np.abs(val_cost - train_cost.mean()).mean(), np.abs(val_cost - np.median(train_cost)).mean())
    assert metrics["best_val_mae"] < 0.8 * constant_mae, (metrics["best_val_mae"], constant_mae)


def test_val_metrics_pool_cells_not_batch_means():
    metric = PooledCellError()
    label = torch.zeros(1, 2, 2)
    one_cell = torch.tensor([[[True, False], [False, False]]])
    metric.update(torch.ones(1, 2, 2), label, one_cell)  # 1 cell, error 1
    three_cells = torch.tensor([[[True, True], [True, False]]])
    metric.update(torch.zeros(1, 2, 2), label, three_cells)  # 3 cells, error 0
    metric.update(torch.ones(1, 2, 2), label, torch.zeros(1, 2, 2, dtype=torch.bool))  # none
    mae, mse = metric.compute()
    assert mae.item() == pytest.approx(0.25) and mse.item() == pytest.approx(0.25)  # batch means: 0.5


def test_empty_mask_and_empty_cloud_train_without_nan(synthetic_dataset, training_config, tmp_path):
    cfg = training_config(tmp_path, synthetic_dataset)
    module = CostmapModule(instantiate(cfg.models.full), instantiate(cfg.loss), instantiate(cfg.train.optimizer))
    frames = ShardedDataset(synthetic_dataset, "train")
    samples = [FrameSamples(frames)[i] for i in range(3)]
    samples[0].points = samples[0].points[:0]  # an empty point cloud
    for s in samples:
        s.mask[:] = False  # no labelled cell anywhere
    batch = collate_frames(samples)
    predicted = module(batch)
    terms = module.loss(predicted, batch.label, batch.mask)
    assert terms.huber.item() == 0.0 and torch.isfinite(terms.total)
    terms.total.backward()
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert torch.isfinite(predicted).all() and predicted.shape == (3, 20, 20)
    for s in samples:
        s.points = s.points[:0]  # every cloud empty: one padding slot, no pillar at all
    nothing = collate_frames(samples)
    assert nothing.points.shape == (3, 1, 6)
    assert torch.isfinite(module(nothing)).all()


def test_missing_dataset_and_unknown_variant_are_one_line_input_errors(synthetic_dataset, tmp_path, training_config):
    with pytest.raises(InputError) as missing:
        train(training_config(tmp_path, tmp_path / "no_dataset"))
    assert "no_dataset" in str(missing.value) and "\n" not in str(missing.value)
    with pytest.raises(InputError, match="variant 'fancy'"):
        train(training_config(tmp_path, synthetic_dataset, "variant=fancy"))


def test_augmented_images_are_encoded_afresh_clean_ones_come_from_the_cache(synthetic_dataset, training_config,
                                                                             tmp_path):
    cfg = training_config(tmp_path, synthetic_dataset)
    module = CostmapModule(instantiate(cfg.models.full), instantiate(cfg.loss), instantiate(cfg.train.optimizer))
    image = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    cached = torch.full((2, 32), 7.0)  # a stand-in cache: any fresh encoding differs from it
    batch = CostmapBatch(points=torch.zeros(2, 1, 6), point_valid=torch.zeros(2, 1, dtype=torch.bool), image=image,
                         label=torch.zeros(2, 20, 20), mask=torch.zeros(2, 20, 20, dtype=torch.bool),
                         image_embedding=cached, embedding_valid=torch.tensor([True, False]),
                         frame_index=torch.arange(2))
    embedding = module.image_embedding(batch)
    assert torch.equal(embedding[0], cached[0])
    torch.testing.assert_close(embedding[1], module.network.encode_image(image[1:])[0])
    batch.image_embedding = batch.embedding_valid = None  # no cache at all: everything encoded
    torch.testing.assert_close(module.image_embedding(batch), module.network.encode_image(image))
