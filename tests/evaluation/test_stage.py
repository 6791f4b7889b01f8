"""The evaluate stage on a tiny model: shared work gives each row's own forward, scores on
observed cells, and the same config and seed give the same ablation.json."""

import json

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from marstrav.config import compose
from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.shards import SYNTHETIC_GRID, ShardedDataset, make_synthetic_dataset
from marstrav.evaluation.corruptions import Corruption, apply_corruption
from marstrav.evaluation.stage import TEST_TIME_ROWS, TRAINED_ROWS, predict_rows, run_evaluate_stage
from marstrav.labels.bev import observed_cells

torch.set_num_threads(2)

TINY = {"pillar_channels": 8, "fpn_channels": 16, "film_hidden_channels": 16, "head_channels": 16,
        "image_encoder.hidden_size": 32, "image_encoder.num_hidden_layers": 2,
        "image_encoder.num_attention_heads": 2, "image_encoder.intermediate_size": 64,
        "image_encoder.image_size_px": 32}


def tiny_config(root=None):
    overrides = [f"bev.{k}={v}" for k, v in SYNTHETIC_GRID.items()]
    overrides += [f"models.{variant}.{k}={v}" for variant in TRAINED_ROWS for k, v in TINY.items()]
    if root is not None:
        overrides += [f"paths.data={root}/data", f"paths.reports={root}/reports", f"paths.cache={root}/cache",
                      "eval.bootstrap.n_boot=200"]
    return compose(overrides)


def tiny_networks(cfg):
    """Random-init variants; FiLM's last layer leaves zero so the image embedding matters."""
    networks = {}
    for seed, variant in enumerate(TRAINED_ROWS):
        torch.manual_seed(seed)
        network = instantiate(cfg.models[variant]).eval()
        if network.film is not None:
            torch.nn.init.normal_(network.film.mlp[-1].weight, std=0.5)
        networks[variant] = network
    return networks


@torch.no_grad()
def one_forward_per_row(batch, networks, corruption, rng):
    """The straightforward computation: every row runs its network's whole forward."""
    full = networks["full"]
    clean = full.encode_image(batch.image) if batch.image_embedding is None else batch.image_embedding
    out = {"full": full(batch.points, batch.point_valid, image_embedding=clean),
           "no_color": networks["no_color"](batch.points, batch.point_valid, image_embedding=clean),
           "no_image_encoder": networks["no_image_encoder"](batch.points, batch.point_valid)}
    for name in TEST_TIME_ROWS:
        inputs = apply_corruption(name, batch.points, batch.point_valid, batch.image, rng, corruption)
        image = inputs.image if inputs.image_changed else None
        out[name] = full(inputs.points, inputs.point_valid, image=image,
                         image_embedding=None if inputs.image_changed else clean)
    return {k: v.numpy() for k, v in out.items()}


@pytest.fixture(scope="module")
def tiny_test_split(tmp_path_factory):
    # 30 frames: the last 6 are the test split, on two routes (route_id = frame // 4).
    folder = make_synthetic_dataset(tmp_path_factory.mktemp("eval") / "dataset", n_frames=30, image_hw=(32, 32),
                                    points_per_frame=600, frames_per_shard=4)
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
    corruption = Corruption()
    fast = predict_rows(batch, networks, corruption, np.random.default_rng(3))
    reference = one_forward_per_row(batch, networks, corruption, np.random.default_rng(3))
    assert sorted(fast) == sorted(reference) == sorted((*TRAINED_ROWS, *TEST_TIME_ROWS))
    for row in reference:  # the same operations on the same tensors: identical, not merely close
        np.testing.assert_array_equal(fast[row], reference[row], err_msg=row)
    # The occluded row reuses the full row's BEV features but not its embedding.
    assert np.abs(fast["occluded_image"] - fast["full"]).max() > 1e-3


@pytest.fixture(scope="module")
def evaluated_twice(tmp_path_factory, tiny_test_split):
    """The stage run twice on random-init checkpoints of the tiny variants."""
    root = tmp_path_factory.mktemp("stage")
    cfg = tiny_config(root)
    cfg.datamodule.dataset_dir = str(tiny_test_split.folder)
    for variant, network in tiny_networks(cfg).items():
        folder = root / "data" / "models" / variant / "checkpoints"
        folder.mkdir(parents=True)
        torch.save({"state_dict": {f"network.{k}": v for k, v in network.state_dict().items()}},
                   folder / "best.ckpt")
    metrics = root / "reports" / "metrics"
    metrics.mkdir(parents=True)
    (metrics / "train_full.json").write_text(json.dumps({"duration_s": 12.5}))
    runs = []
    for _ in range(2):
        results = run_evaluate_stage(cfg)
        runs.append((results, (metrics / "ablation.json").read_bytes(),
                     json.loads((metrics / "evaluate.json").read_text())))
    return root, runs


def test_same_config_and_seed_give_the_same_ablation_json(evaluated_twice):
    _, ((results, first, evaluate), (_, second, _)) = evaluated_twice
    assert first == second
    stored = json.loads(first)
    assert "stage_durations_s" not in stored and "duration" not in first.decode()
    assert evaluate["stage_durations_s"] == {"train_full": 12.5} and evaluate["duration_s"] > 0
    assert results.stage_durations_s == {"train_full": 12.5}
    assert sorted(stored["rows_observed_cells"]) == sorted(stored["rows"])


def test_observed_cell_metrics_match_a_recomputation(evaluated_twice, tiny_test_split):
    root, ((results, _, _), _) = evaluated_twice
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
