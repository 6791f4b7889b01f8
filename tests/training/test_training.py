"""train(cfg) on the synthetic dataset: learning, determinism, resume, MLflow, bad input."""

import copy
import json
import re

import lightning as L
import mlflow
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback
from safetensors.torch import load_file

from marstrav.data.datamodule import CostmapBatch, FrameSamples, collate_frames
from marstrav.data.shards import ShardedDataset
from marstrav.errors import InputError
from marstrav.models.checkpoint import load_network_weights
from marstrav.models.variants import variant_config
from marstrav.testing.dataset import make_synthetic_dataset
from marstrav.training.module import CostmapModule, PooledCellError
from marstrav.training.stage import _resume_point, _run_fingerprint, train

PEAK_LR = 1.5e-4  # the default experiment's peak lr (conf/experiment/default.yaml; conf/train: the paper's 1e-4)


class SimulatedCrash(Exception):
    pass


class CrashAt(Callback):
    """Dies at the start of the batch after `step` optimizer steps, or in that step's check."""

    def __init__(self, step, during_check=False):
        self.step, self.during_check = step, during_check

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.global_step == self.step and not self.during_check:
            raise SimulatedCrash(f"killed at step {self.step}")

    def on_validation_start(self, trainer, pl_module):
        if trainer.global_step == self.step and self.during_check:
            raise SimulatedCrash(f"killed in the check of step {self.step}")


class FirstPrediction(Callback):
    """Keeps what a copy of the network predicts (eval mode) before the first step."""

    def on_train_start(self, trainer, pl_module):
        batch = next(iter(trainer.datamodule.val_dataloader()))
        network = copy.deepcopy(pl_module.network).eval()  # a copy: the run itself is untouched
        with torch.no_grad():
            self.costmap = network(batch.points, batch.point_valid, image=batch.image)


def weights(root, variant="full", name="last"):
    return torch.load(root / f"data/models/{variant}/checkpoints/{name}.ckpt", weights_only=True)["state_dict"]


def run_state(root, variant="full"):
    return json.loads((root / f"data/models/{variant}/checkpoints/run.json").read_text())


def outputs(root, variant="full"):
    """The files a repeat must reproduce byte for byte: metrics and curves."""
    return {
        name: path.read_bytes()
        for name, path in (
            ("metrics", root / f"reports/metrics/train_{variant}.json"),
            ("curves.json", root / f"data/models/{variant}/curves.json"),
            ("curves.csv", root / f"data/models/{variant}/curves.csv"),
        )
    }


def train_in(root, cfg, **kwargs):
    """train(cfg) with `root` as the working directory, so metrics hold root-relative paths."""
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(root)
        return train(cfg, **kwargs)


def assert_same_weights(a, b):
    assert a.keys() == b.keys()
    different = [k for k in a if not torch.equal(a[k], b[k])]
    assert not different, f"{len(different)} tensors differ, e.g. {different[:3]}"


@pytest.fixture(scope="module")
def reference(tmp_path_factory, synthetic_dataset, training_config):
    """One uninterrupted run of the full variant: 4 steps, 2 per epoch (14 frames, batch 7),
    augmented; validated at steps 2 and 4, warm-up 2 steps, then cosine to 0 at step 4."""
    root = tmp_path_factory.mktemp("reference")
    cfg = training_config(root, synthetic_dataset)
    return root, cfg, train_in(root, cfg)


def test_two_runs_with_one_seed_give_identical_files_and_weights(
    reference, synthetic_dataset, tmp_path, training_config
):
    root, _, metrics = reference
    torch.set_num_threads(1)  # the config's train.num_threads (2) applies inside train() only
    try:
        again = train_in(tmp_path, training_config(tmp_path, synthetic_dataset))
        threads = torch.get_num_threads()
    finally:
        torch.set_num_threads(2)
    assert again == metrics and outputs(tmp_path) == outputs(root)  # byte for byte
    assert json.loads(outputs(root)["metrics"]) == metrics
    assert run_state(tmp_path)["mlflow_run_id"] != run_state(root)["mlflow_run_id"]  # run-specific: not in metrics
    for name in ("last", "best"):
        assert_same_weights(weights(root, name=name), weights(tmp_path, name=name))
    # train() hands torch's flags and thread count back
    assert not torch.are_deterministic_algorithms_enabled() and threads == 1
    # Run again on finished checkpoints: nothing left to train, the same metrics and curves.
    assert train_in(tmp_path, training_config(tmp_path, synthetic_dataset)) == metrics
    assert outputs(tmp_path) == outputs(root)


@pytest.mark.parametrize(
    "crash_step, during_check, saved_step, saved_epoch", [(3, False, 3, 1), (2, False, 2, 0), (2, True, 1, 0)]
)
def test_killed_run_resumes_to_the_same_weights_and_metrics(
    reference, synthetic_dataset, tmp_path, training_config, crash_step, during_check, saved_step, saved_epoch
):
    # last.ckpt is written every step but the checked ones (2, 4), and after every check.
    # Killed before step 4 (mid-epoch 1): resumes from step 3. Before step 3: from after
    # the check of step 2 (end of epoch 0). In that check: from step 1, and redoes step 2
    # and its check (a step-2 checkpoint from before the check would skip the check).
    root, _, metrics = reference
    cfg = training_config(tmp_path, synthetic_dataset)
    first = FirstPrediction()
    with pytest.raises(SimulatedCrash):
        train_in(tmp_path, cfg, extra_callbacks=[CrashAt(crash_step, during_check), first])
    # The untrained network predicts the train split's mean label everywhere.
    label_mean = metrics["train_label_mean"]
    torch.testing.assert_close(first.costmap, torch.full_like(first.costmap, label_mean))
    checkpoint = torch.load(tmp_path / "data/models/full/checkpoints/last.ckpt", weights_only=True)
    assert checkpoint["global_step"] == saved_step and checkpoint["epoch"] == saved_epoch
    run_id = run_state(tmp_path)["mlflow_run_id"]

    resumed = train_in(tmp_path, cfg)
    assert resumed == metrics and outputs(tmp_path) == outputs(root)
    assert run_state(tmp_path)["mlflow_run_id"] == run_id  # one MLflow run
    assert_same_weights(weights(root), weights(tmp_path))
    assert_same_weights(weights(root, name="best"), weights(tmp_path, name="best"))


def test_checkpoints_of_another_config_are_not_resumed(tmp_path):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    torch.save({"state_dict": {}}, folder / "last.ckpt")
    (folder / "run.json").write_text(json.dumps({"fingerprint": "abc", "mlflow_run_id": "r1"}))
    assert _resume_point(folder, "abc") == (str(folder / "last.ckpt"), "r1")
    assert _resume_point(folder, "changed") == (None, None)
    assert not folder.exists()  # stale checkpoints are cleared, not mixed with new ones


def test_a_truncated_last_checkpoint_or_bad_run_json_is_not_resumed(tmp_path, caplog):
    folder = tmp_path / "checkpoints"
    folder.mkdir()
    torch.save({"state_dict": {"w": torch.zeros(1000)}}, folder / "last.ckpt")
    cut = (folder / "last.ckpt").read_bytes()
    (folder / "last.ckpt").write_bytes(cut[: len(cut) // 2])
    (folder / "run.json").write_text(json.dumps({"fingerprint": "abc", "mlflow_run_id": "r1"}))
    assert _resume_point(folder, "abc") == (None, None)
    assert "last.ckpt: truncated or corrupt (no zip directory); starting afresh" in caplog.text
    assert not folder.exists()
    folder.mkdir()
    torch.save({"state_dict": {}}, folder / "last.ckpt")
    (folder / "run.json").write_text('{"fingerprint": "ab')  # cut short
    assert _resume_point(folder, "abc") == (None, None)


def test_a_run_whose_last_checkpoint_was_cut_short_retrains_to_the_same_result(
    reference, synthetic_dataset, tmp_path, training_config
):
    root, _, metrics = reference
    cfg = training_config(tmp_path, synthetic_dataset)
    with pytest.raises(SimulatedCrash):
        train_in(tmp_path, cfg, extra_callbacks=[CrashAt(3)])
    last = tmp_path / "data/models/full/checkpoints/last.ckpt"
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    assert train_in(tmp_path, cfg) == metrics and outputs(tmp_path) == outputs(root)
    assert_same_weights(weights(root, name="best"), weights(tmp_path, name="best"))


@pytest.mark.parametrize("damage", ["truncated", "foreign"])
def test_an_unreadable_best_checkpoint_is_a_one_line_input_error(reference, tmp_path, damage):
    root, cfg, _ = reference
    best = (root / "data/models/full/checkpoints/best.ckpt").read_bytes()
    broken = tmp_path / "best.ckpt"
    broken.write_bytes(best[: len(best) // 3] if damage == "truncated" else b"\x80\x04not a checkpoint")
    with pytest.raises(InputError) as error:
        load_network_weights(instantiate(variant_config(cfg, "full")), broken)
    cause = {
        "truncated": "truncated or corrupt (its zip directory is missing)",
        "foreign": "not a PyTorch tensor file (not a zip checkpoint, or it holds objects other than tensors)",
    }
    assert (
        str(error.value)
        == f"{broken}: cannot read the checkpoint: {cause[damage]}; retrain it (dvc repro train@<variant>)"
    )


def test_fingerprint_ignores_when_to_validate_but_not_the_recipe(reference, synthetic_dataset, training_config):
    root, cfg, _ = reference
    datamodule = instantiate(cfg.datamodule)
    base = _run_fingerprint(cfg, datamodule)
    checked = training_config(
        root, synthetic_dataset, "train.max_epochs=9", "train.val_every_n_steps=1", "train.patience_checks=3"
    )
    assert _run_fingerprint(checked, datamodule) == base
    # max_steps too: the lr schedule decays over it, so a longer budget is another run
    for change in (
        "train.optimizer.lr=0.01",
        "train.augment.rotation_max_deg=3",
        "loss.delta=0.2",
        "model.head_channels=8",
        "train.max_steps=5",
        "train.lr_schedule.warmup_steps=0",
    ):
        assert _run_fingerprint(training_config(root, synthetic_dataset, change), datamodule) != base, change


def test_mlflow_run_holds_params_curves_tags_artifacts_and_the_model(reference, synthetic_dataset, tmp_path):
    root, cfg, metrics = reference
    client = mlflow.tracking.MlflowClient(cfg.tracking.uri)
    run = client.get_run(run_state(root)["mlflow_run_id"])
    assert run.info.run_name == "train@full" and run.info.status == "FINISHED"
    assert run.data.params["train.optimizer.lr"] == "0.00015"  # the default experiment's peak
    assert run.data.params["model.backbone_depth"] == "18"
    tags = run.data.tags
    assert tags["marstrav.stage"] == "train" and tags["variant"] == "full"
    assert tags["git_commit"] == tags["mlflow.source.git.commit"]
    assert re.fullmatch(r"[0-9a-f]{40}|unknown", tags["git_commit"])
    assert re.fullmatch(r"[0-9a-f]{12}", tags["marstrav.repro_id"]) and tags["git_dirty"] in ("True", "False")
    assert tags["image_encoder_pretrained"] == "false"
    assert (tags["image_encoder"], tags["image_encoder_sha256"]) == ("random", "none")
    assert tags["input_data_hash"] == ShardedDataset(synthetic_dataset).fingerprint()
    (logged,) = run.inputs.dataset_inputs  # the dataset as the run's input, its fingerprint as digest
    assert (logged.dataset.name, logged.dataset.digest) == ("dataset", tags["input_data_hash"][:36])
    assert [(t.key, t.value) for t in logged.tags] == [("mlflow.data.context", "training")]
    history = client.get_metric_history(run.info.run_id, "val/mae")
    assert [h.step for h in history] == [2, 4]  # every val_every_n_steps = 2 steps
    assert history[-1].value == pytest.approx(metrics["val/mae"])
    artifacts = {
        a.path
        for folder in ("", "checkpoints", "figures", "curves")
        for a in client.list_artifacts(run.info.run_id, folder)
    }
    assert {"config.yaml", "figures/train_costmaps_full.png", "curves/curves.csv", "curves/curves.json"} <= artifacts
    assert not [a for a in artifacts if a.endswith(".ckpt")]  # the model holds the weights, not Adam's state
    # best.ckpt's weights as a registered model version, alias = variant (the alias moves to
    # the latest full model of this session's store; tests/models/test_mlflow_model.py loads one)
    assert client.get_model_version_by_alias("marstrav-costmap", "full").tags["variant"] == "full"
    version = client.search_model_versions(f"name='marstrav-costmap' and run_id='{run.info.run_id}'")[0]
    model = mlflow.artifacts.download_artifacts(
        f"models:/marstrav-costmap/{version.version}", tracking_uri=cfg.tracking.uri, dst_path=str(tmp_path)
    )
    best = torch.load(root / "data/models/full/checkpoints/best.ckpt", weights_only=True)
    assert load_file(f"{model}/artifacts/weights.safetensors").keys() == best["state_dict"].keys()
    curves = json.loads((root / "data/models/full/curves.json").read_text())
    assert [(row["step"], row["epoch"]) for row in curves] == [(2, 0), (4, 1)]
    # lr of the next step: warm-up over 2 steps reaches the peak, cosine ends at 0 at max_steps
    assert [row["lr"] for row in curves] == [pytest.approx(PEAK_LR), 0.0]
    assert curves[-1]["val_mae"] == metrics["val/mae"]
    assert metrics["best_val_mae"] == min(row["val_mae"] for row in curves)
    assert metrics["global_step"] == 4 and metrics["validation_checks"] == 2


def test_checkpoints_leave_out_the_frozen_encoder_and_reload(reference, synthetic_dataset, training_config):
    root, cfg, metrics = reference
    best = root / metrics["best_checkpoint"]  # relative to the run's working directory
    assert metrics["best_checkpoint"] == "data/models/full/checkpoints/best.ckpt"
    state = torch.load(best, weights_only=True)
    assert not [k for k in state["state_dict"] if k.startswith("network.image_encoder.")]
    network = load_network_weights(instantiate(variant_config(cfg, "full")), best)
    assert torch.equal(network.head.reduce.weight, state["state_dict"]["network.head.reduce.weight"])
    other = instantiate(variant_config(training_config(root, synthetic_dataset, "image_encoder.seed=1"), "full"))
    with pytest.raises(ValueError, match="another image encoder"):
        load_network_weights(other, best)


def test_training_lowers_val_mae_well_below_the_constant_predictor(tmp_path, training_config):
    # A 36 x 36 grid (7.2 m at 0.2 m), not the 20 x 20 one: there ResNet-18's stride-32
    # level is 1 x 1, its BatchNorm statistics come from one value per frame, and the
    # eval-mode network drifts from the trained one. 120 train frames, batches of 16,
    # 200 steps with warm-up and cosine decay: a fixed budget, so a fixed margin.
    grid = {"x_min_m": -3.6, "x_max_m": 3.6, "y_min_m": -3.6, "y_max_m": 3.6, "cell_size_m": 0.2}
    dataset = make_synthetic_dataset(tmp_path / "dataset", n_frames=200, grid=grid, seed=1, points_per_frame=8000)
    cfg = training_config(
        tmp_path,
        dataset,
        *[f"bev.{k}={v}" for k, v in grid.items()],
        "model.max_pillars=1296",
        "train.max_steps=200",
        "train.val_every_n_steps=30",
        "train.batch_size=16",
        "train.optimizer.lr=1e-3",
        "train.lr_schedule.warmup_steps=10",
        "datamodule.augment=null",
        "train.checkpoint_every_n_steps=1000",
        variant="no_image_encoder",
    )
    metrics = train(cfg)
    train_frames, val_frames = ShardedDataset(dataset, "train"), ShardedDataset(dataset, "val")
    train_cost = np.concatenate([f.label[f.mask] for f in train_frames])
    val_cost = np.concatenate([f.label[f.mask] for f in val_frames])
    assert metrics["train_label_mean"] == pytest.approx(train_cost.astype(np.float64).mean(), rel=1e-9)
    # The best constant under MAE is the median; the mean is the brief's baseline.
    constant_mae = min(np.abs(val_cost - train_cost.mean()).mean(), np.abs(val_cost - np.median(train_cost)).mean())
    ratio = metrics["best_val_mae"] / constant_mae
    assert ratio < 0.6, (
        f"best val MAE {metrics['best_val_mae']:.4f} is {ratio:.3f} x the constant "
        f"predictor's {constant_mae:.4f} (want < 0.6)"
    )
    curves = json.loads((tmp_path / "data/models/no_image_encoder/curves.json").read_text())
    assert [row["step"] for row in curves] == [30, 60, 90, 120, 150, 180, 200]  # the last step too
    print(f"best val MAE {metrics['best_val_mae']:.4f} = {ratio:.3f} x constant {constant_mae:.4f}")


def test_lr_warms_up_linearly_then_decays_by_cosine_to_max_steps(synthetic_dataset, training_config, tmp_path):
    cfg = training_config(
        tmp_path,
        synthetic_dataset,
        "train.optimizer.lr=1e-3",
        "train.max_steps=100",
        "train.lr_schedule.warmup_steps=10",
        "train.lr_schedule.final_lr_ratio=0.1",
        variant="no_image_encoder",
    )
    module = CostmapModule(
        instantiate(variant_config(cfg, "no_image_encoder")),
        instantiate(cfg.loss),
        instantiate(cfg.train.optimizer),
        instantiate(cfg.train.lr_schedule),
    )
    module.trainer = L.Trainer(
        max_steps=cfg.train.max_steps,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    config = module.configure_optimizers()
    assert config["lr_scheduler"]["interval"] == "step" and isinstance(config["optimizer"], torch.optim.Adam)
    optimizer, scheduler = config["optimizer"], config["lr_scheduler"]["scheduler"]
    lrs = []
    for _ in range(101):  # the lr each step uses; step 100 = max_steps
        lrs.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert lrs[0] == pytest.approx(1e-4)  # (0 + 1) / 10 of the peak: step 0 already learns
    assert lrs[9] == pytest.approx(1e-3) and lrs[10] == pytest.approx(1e-3)  # end of warm-up: the peak
    # half-way through the decay: 0.1 + 0.9 * (1 + cos(pi / 2)) / 2 = 0.55 of the peak
    assert lrs[55] == pytest.approx(5.5e-4)
    assert lrs[100] == pytest.approx(1e-4)  # final_lr_ratio of the peak at max_steps
    assert all(a < b for a, b in zip(lrs[:10], lrs[1:10])) and all(a > b for a, b in zip(lrs[10:100], lrs[11:]))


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
    module = CostmapModule(
        instantiate(variant_config(cfg, "full")), instantiate(cfg.loss), instantiate(cfg.train.optimizer)
    )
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
    # a warm-up longer than the budget: refused before training, not a traceback from inside fit
    with pytest.raises(InputError, match=r"warmup_steps must lie in 0 \.\. train.max_steps \(4\), got 10"):
        train(training_config(tmp_path, synthetic_dataset, "train.max_steps=4", "train.lr_schedule.warmup_steps=10"))


def test_augmented_images_are_encoded_afresh_clean_ones_come_from_the_cache(
    synthetic_dataset, training_config, tmp_path
):
    cfg = training_config(tmp_path, synthetic_dataset)
    module = CostmapModule(
        instantiate(variant_config(cfg, "full")), instantiate(cfg.loss), instantiate(cfg.train.optimizer)
    )
    image = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    cached = torch.full((2, 32), 7.0)  # a stand-in cache: any fresh encoding differs from it
    batch = CostmapBatch(
        points=torch.zeros(2, 1, 6),
        point_valid=torch.zeros(2, 1, dtype=torch.bool),
        image=image,
        label=torch.zeros(2, 20, 20),
        mask=torch.zeros(2, 20, 20, dtype=torch.bool),
        image_embedding=cached,
        embedding_valid=torch.tensor([True, False]),
        frame_index=torch.arange(2),
    )
    embedding = module.image_embedding(batch)
    assert torch.equal(embedding[0], cached[0])
    torch.testing.assert_close(embedding[1], module.network.encode_image(image[1:])[0])
    batch.image_embedding = batch.embedding_valid = None  # no cache at all: everything encoded
    torch.testing.assert_close(module.image_embedding(batch), module.network.encode_image(image))


class TrainedWeights(Callback):
    """The trained (not averaged) value of one tensor after every optimiser step."""

    def __init__(self, name):
        self.name, self.after_step = name, {}

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.after_step[trainer.global_step] = pl_module.state_dict()[self.name].detach().clone()


EMA = ("train.weight_averaging={decay: 0.5, start_step: 2}",)


@pytest.fixture(scope="module")
def ema_run(tmp_path_factory, synthetic_dataset, training_config):
    root = tmp_path_factory.mktemp("ema")
    recorder = TrainedWeights("network.head.reduce.weight")
    cfg = training_config(root, synthetic_dataset, *EMA)
    return root, cfg, train_in(root, cfg, extra_callbacks=[recorder]), recorder.after_step


def test_weight_averaging_keeps_the_ema_of_the_trained_weights_worked_by_hand(ema_run):
    # decay 0.5 from step 2 on: ema(2) = w2, ema(3) = (w2 + w3) / 2, ema(4) = (ema(3) + w4) / 2
    root, _, metrics, w = ema_run
    ema = 0.5 * (0.5 * (w[2] + w[3])) + 0.5 * w[4]
    last = torch.load(root / "data/models/full/checkpoints/last.ckpt", weights_only=True)
    torch.testing.assert_close(last["state_dict"]["network.head.reduce.weight"], ema)
    torch.testing.assert_close(last["current_model_state"]["network.head.reduce.weight"], w[4], rtol=0, atol=0)
    assert not torch.allclose(ema, w[4])  # the average is not the trained weights
    for state in (last["state_dict"], last["current_model_state"]):  # the frozen encoder stays out of both
        assert not [k for k in state if k.startswith("network.image_encoder.")]
    # The best checkpoint, which evaluation loads, holds the average of its step.
    best = torch.load(root / metrics["best_checkpoint"], weights_only=True)
    expected = w[2] if metrics["best_step"] == 2 else ema
    torch.testing.assert_close(best["state_dict"]["network.head.reduce.weight"], expected)


def test_weight_averaged_run_resumes_to_the_same_average(ema_run, synthetic_dataset, tmp_path, training_config):
    root, _, metrics, _ = ema_run
    cfg = training_config(tmp_path, synthetic_dataset, *EMA)
    with pytest.raises(SimulatedCrash):
        train_in(tmp_path, cfg, extra_callbacks=[CrashAt(3)])
    assert train_in(tmp_path, cfg) == metrics and outputs(tmp_path) == outputs(root)
    for name in ("last", "best"):
        assert_same_weights(weights(root, name=name), weights(tmp_path, name=name))


def test_weight_averaging_decay_must_lie_between_0_and_1(synthetic_dataset, tmp_path, training_config):
    cfg = training_config(tmp_path, synthetic_dataset, "train.weight_averaging={decay: 1.5}")
    with pytest.raises(ValueError, match=r"decay must be in \(0, 1\), got 1.5"):
        train_in(tmp_path, cfg)


def test_the_curves_are_copied_beside_the_metrics_for_dvc_plots(reference):
    root, _, _ = reference
    copied = root / "reports/metrics/curves_full.csv"
    assert copied.read_bytes() == (root / "data/models/full/curves.csv").read_bytes()
    header, *rows = copied.read_text().splitlines()
    assert header.split(",")[:5] == ["step", "epoch", "train_loss", "val_loss", "val_mae"]
    assert [int(r.split(",")[0]) for r in rows] == [2, 4]  # the reference run's checks


def test_a_network_grid_that_is_not_the_datasets_is_one_line_before_training(
    tmp_path, synthetic_dataset, training_config
):
    # the synthetic dataset's grid is x, y in [-2, 2] m at 0.2 m; a 3 m x_max gives the network 25 rows, not 20
    with pytest.raises(InputError) as caught:
        train(training_config(tmp_path, synthetic_dataset, "bev.x_max_m=3.0"))
    assert caught.value.source == str(synthetic_dataset / "index.json")
    assert caught.value.cause.startswith(
        "the network's BEV grid (model.grid) is not the dataset's: x_max_m 3.0 vs 2.0;"
    )
    assert not (tmp_path / "data" / "models").exists()  # nothing written


def test_grid_mismatch_names_each_differing_field():
    from marstrav.bev_grid import BevGrid, grid_mismatch

    network = BevGrid(x_min_m=-2.0, x_max_m=10.0, y_min_m=-4.0, y_max_m=4.0, z_min_m=-3.0, z_max_m=3.0, cell_size_m=0.2)
    same = {"x_min_m": -2.0, "x_max_m": 10.0, "y_min_m": -4.0, "y_max_m": 4.0, "cell_size_m": 0.2}
    assert grid_mismatch(network, same) is None  # z limits are the network's own: the index holds none
    assert grid_mismatch(network, {**same, "cell_size_m": 0.1, "y_min_m": -5.0}) == (
        "the network's BEV grid (model.grid) is not the dataset's: y_min_m -4.0 vs -5.0, cell_size_m 0.2 vs 0.1"
    )
