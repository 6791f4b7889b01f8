"""The evaluate stage on a tiny model: shared work gives each row's own forward, scores on
observed cells, the same config and seed give the same ablation.json, and the run links to
the training runs (run.json beside each variant's checkpoints)."""

import importlib.util
import json

import mlflow
import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from marstrav.config import REPO_ROOT, compose
from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.shards import ShardedDataset
from marstrav.errors import InputError
from marstrav.evaluation.corruptions import apply_corruption
from marstrav.evaluation.stage import TEST_TIME_ROWS, TRAINED_ROWS, predict_rows, run_evaluate_stage
from marstrav.io.files import write_json
from marstrav.labels.bev import observed_cells
from marstrav.layout import Layout
from marstrav.models.variants import variant_config
from marstrav.testing.config import TINY_ENCODER, typed_config
from marstrav.testing.dataset import SYNTHETIC_GRID, make_synthetic_dataset

torch.set_num_threads(2)

TINY = {"pillar_channels": 8, "fpn_channels": 16, "film_hidden_channels": 16, "head_channels": 16}


def tiny_config(root=None):
    overrides = [f"bev.{k}={v}" for k, v in SYNTHETIC_GRID.items()]
    overrides += [f"model.{k}={v}" for k, v in TINY.items()]
    overrides += TINY_ENCODER
    if root is not None:
        overrides += [
            f"paths.data={root}/data",
            f"paths.reports={root}/reports",
            f"paths.cache={root}/cache",
            "eval.bootstrap.n_boot=200",
        ]
    return compose(overrides)


def tiny_networks(cfg):
    """Random-init variants; FiLM's last layer leaves zero so the image embedding matters."""
    networks = {}
    for seed, variant in enumerate(TRAINED_ROWS):
        torch.manual_seed(seed)
        network = instantiate(variant_config(cfg, variant)).eval()
        if network.film is not None:
            torch.nn.init.normal_(network.film.mlp[-1].weight, std=0.5)
        networks[variant] = network
    return networks


@torch.no_grad()
def one_forward_per_row(batch, networks, corruption, rng):
    """The straightforward computation: every row runs its network's whole forward."""
    full = networks["full"]
    clean = full.encode_image(batch.image) if batch.image_embedding is None else batch.image_embedding
    out = {
        "full": full(batch.points, batch.point_valid, image_embedding=clean),
        "no_color": networks["no_color"](batch.points, batch.point_valid, image_embedding=clean),
        "no_image_encoder": networks["no_image_encoder"](batch.points, batch.point_valid),
    }
    for name in TEST_TIME_ROWS:
        inputs = apply_corruption(name, batch.points, batch.point_valid, batch.image, rng, corruption)
        image = inputs.image if inputs.image_changed else None
        out[name] = full(
            inputs.points, inputs.point_valid, image=image, image_embedding=None if inputs.image_changed else clean
        )
    return {k: v.numpy() for k, v in out.items()}


@pytest.fixture(scope="module")
def tiny_test_split(tmp_path_factory):
    # 30 frames: the last 6 are the test split, on two routes (route_id = frame // 4).
    folder = make_synthetic_dataset(
        tmp_path_factory.mktemp("eval") / "dataset",
        n_frames=30,
        image_hw=(32, 32),
        points_per_frame=600,
        frames_per_shard=4,
    )
    return ShardedDataset(folder, "test")


@pytest.mark.parametrize("cached_embedding", [True, False])
def test_shared_work_gives_every_rows_own_forward(tiny_test_split, cached_embedding):
    cfg = tiny_config()
    networks = tiny_networks(cfg)
    samples = [FrameSamples(tiny_test_split)[i] for i in range(len(tiny_test_split))]
    samples[1].points = samples[1].points[:350]  # a smaller cloud: the batch carries padding
    batch = collate_frames(samples)
    assert not batch.point_valid.all()
    if cached_embedding:
        with torch.no_grad():
            batch.image_embedding = networks["full"].encode_image(batch.image)
    corruption = typed_config("eval.corruptions")
    fast = predict_rows(batch, networks, corruption, np.random.default_rng(3))
    reference = one_forward_per_row(batch, networks, corruption, np.random.default_rng(3))
    assert sorted(fast) == sorted(reference) == sorted((*TRAINED_ROWS, *TEST_TIME_ROWS))
    for row in reference:  # the same operations on the same tensors: identical, not merely close
        np.testing.assert_array_equal(fast[row], reference[row], err_msg=row)
    # The occluded row reuses the full row's BEV features but not its embedding.
    assert np.abs(fast["occluded_image"] - fast["full"]).max() > 1e-3


def evaluate_script():
    """pipelines/evaluate.py as a module (its main(cfg) runs the stage on a composed config)."""
    spec = importlib.util.spec_from_file_location("evaluate_script", REPO_ROOT / "pipelines" / "evaluate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# What the train stage leaves in data/models/<variant>/checkpoints/run.json: training/stage.py
# writes the recipe fingerprint and the MLflow run id, pipelines/train.py adds the duration.
RUN_STATES = {
    "full": {"fingerprint": "f" * 64, "mlflow_run_id": "run-of-full", "duration_s": 12.5},
    "no_color": {"fingerprint": "c" * 64, "mlflow_run_id": "run-of-no-color", "duration_s": 20.25},
    "no_image_encoder": {"fingerprint": "e" * 64, "mlflow_run_id": "run-of-no-image-encoder", "duration_s": 7.0},
}


@pytest.fixture(scope="module")
def evaluated_twice(tmp_path_factory, tiny_test_split):
    """The stage run twice on random-init checkpoints of the tiny variants: once by
    run_evaluate_stage, once by the stage script's main, into an MLflow store."""
    root = tmp_path_factory.mktemp("stage")
    cfg = tiny_config(root)
    cfg.datamodule.dataset_dir = str(tiny_test_split.folder)
    cfg.tracking.uri = f"sqlite:///{root}/mlflow.db"
    cfg.tracking.artifact_root = str(root / "mlartifacts")
    for variant, network in tiny_networks(cfg).items():
        folder = root / "data" / "models" / variant / "checkpoints"
        folder.mkdir(parents=True)
        torch.save({"state_dict": {f"network.{k}": v for k, v in network.state_dict().items()}}, folder / "best.ckpt")
        write_json(folder / "run.json", RUN_STATES[variant])
    metrics = root / "reports" / "metrics"
    metrics.mkdir(parents=True)
    write_json(metrics / "dataset.json", {"frames": {"total": 30}, "duration_s": 30.0})
    # the train stage's metrics file: no run-specific facts (neither duration nor run id)
    write_json(metrics / "train_full.json", {"best_val_mae": 0.1, "global_step": 4})
    runs = []
    for main in (run_evaluate_stage, evaluate_script().main):
        results = main(cfg)
        runs.append(
            (results, (metrics / "ablation.json").read_bytes(), json.loads((metrics / "evaluate.json").read_text()))
        )
    client = mlflow.tracking.MlflowClient(cfg.tracking.uri)
    evaluate_runs = client.search_runs(
        [client.get_experiment_by_name(cfg.tracking.experiment).experiment_id], "tags.`marstrav.stage` = 'evaluate'"
    )
    assert len(evaluate_runs) == 1
    return root, runs, evaluate_runs[0]


def test_same_config_and_seed_give_the_same_ablation_json(evaluated_twice):
    _, ((results, first, evaluate), (_, second, _)), _ = evaluated_twice
    assert first == second
    stored = json.loads(first)
    assert "stage_durations_s" not in stored and "duration" not in first.decode()
    assert sorted(stored["rows_observed_cells"]) == sorted(stored["rows"])


def test_the_report_gathers_stage_durations_from_metrics_and_run_json(evaluated_twice):
    from marstrav.reporting.report import stage_durations

    root, ((results, _, evaluate), _), _ = evaluated_twice
    # evaluate reads no other stage's files: the report stage gathers the durations
    assert results.stage_durations_s == {} and "stage_durations_s" not in evaluate
    durations = stage_durations(Layout.from_paths(tiny_config(root).paths), TRAINED_ROWS)
    # dataset.json's 30.0, run.json's 12.5, 20.25 and 7.0, and evaluate.json's own
    assert {k: v for k, v in durations.items() if k != "evaluate"} == {
        "dataset": 30.0,
        "train_full": 12.5,
        "train_no_color": 20.25,
        "train_no_image_encoder": 7.0,
    }
    stored = json.loads((root / "reports" / "metrics" / "evaluate.json").read_text())  # the second run's
    assert durations["evaluate"] == stored["duration_s"] > 0


def test_evaluate_run_is_tagged_with_the_training_runs(evaluated_twice):
    *_, run = evaluated_twice
    assert {k: v for k, v in run.data.tags.items() if k.startswith("model_run.")} == {
        "model_run.full": "run-of-full",
        "model_run.no_color": "run-of-no-color",
        "model_run.no_image_encoder": "run-of-no-image-encoder",
    }
    assert run.info.status == "FINISHED" and "full.mae" in run.data.metrics


def test_a_variant_without_run_json_gets_no_tag_and_no_duration(tmp_path):
    cfg = tiny_config(tmp_path)
    folder = tmp_path / "data" / "models" / "no_color" / "checkpoints"
    folder.mkdir(parents=True)
    write_json(folder / "run.json", {"fingerprint": "c" * 64, "mlflow_run_id": "r1"})  # training not finished
    assert evaluate_script()._model_runs(cfg) == {"model_run.no_color": "r1"}
    from marstrav.reporting.report import stage_durations

    assert stage_durations(Layout.from_paths(cfg.paths), TRAINED_ROWS) == {}


@pytest.mark.parametrize(
    "content, cause",
    [
        ("{not json", "not valid JSON"),
        ('["r1"]', "expected a JSON object, got list"),
        ('{"mlflow_run_id": "r1", "duration_s": "12 s"}', "duration_s is '12 s'"),
    ],
)
def test_a_malformed_run_json_is_one_line_naming_the_file(tmp_path, tiny_test_split, content, cause):
    cfg = tiny_config(tmp_path)
    cfg.datamodule.dataset_dir = str(tiny_test_split.folder)
    path = tmp_path / "data" / "models" / "full" / "checkpoints" / "run.json"
    path.parent.mkdir(parents=True)
    path.write_text(content)
    from marstrav.reporting.report import stage_durations

    for read in (evaluate_script()._model_runs, lambda c: stage_durations(Layout.from_paths(c.paths), TRAINED_ROWS)):
        with pytest.raises(InputError) as caught:
            read(cfg)
        assert caught.value.source == str(path) and cause in caught.value.cause
        assert "\n" not in str(caught.value)


def test_observed_cell_metrics_match_a_recomputation(evaluated_twice, tiny_test_split):
    root, ((results, _, _), _), _ = evaluated_twice
    frames = [tiny_test_split[i] for i in range(len(tiny_test_split))]
    label = np.stack([f.label for f in frames]).astype(np.float64)
    mask = np.stack([f.mask for f in frames])
    observed = mask & np.stack([observed_cells(f.points, tiny_test_split.grid) for f in frames])
    assert 0 < observed.sum() < mask.sum()  # the synthetic clouds leave some labelled cells empty
    for row, result in results.observed_rows.items():
        predicted = np.load(root / "data" / "eval" / "predictions" / f"{row}.npy").astype(np.float64)
        assert result.n_cells == int(observed.sum()), row
        assert result.mae == pytest.approx(np.abs(predicted - label)[observed].mean(), abs=1e-3), row
        assert results.rows[row].n_cells == int(mask.sum()), row
    assert results.observed_rows["full"].delta_mae == 0.0
