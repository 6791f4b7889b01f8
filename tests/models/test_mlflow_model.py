"""The costmap network as a registered MLflow model: log, alias, load, predict the same numbers.

A tiny random-init network per variant (the `random` image encoder, 20 x 20 grid),
saved as training saves best.ckpt, logged into a SQLite store under tmp_path; loaded
back through `models:/marstrav-costmap@<variant>`, it must give the in-memory
network's costmap of a dataset frame, bit for bit.
"""

from __future__ import annotations

import mlflow
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from safetensors import safe_open

from marstrav.config import compose
from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.shards import ShardedDataset
from marstrav.models.checkpoint import load_network_weights, strip_frozen_encoder
from marstrav.models.mlflow_model import REGISTERED_MODEL, WEIGHTS_FILE, log_costmap_model
from marstrav.models.variants import variant_config
from marstrav.testing.config import TINY_ENCODER
from marstrav.testing.dataset import SYNTHETIC_GRID, make_synthetic_dataset
from marstrav.tracking import stage_run

torch.set_num_threads(2)

VARIANTS = ("full", "no_image_encoder")
TINY = [f"model.{k}=16" for k in ("pillar_channels", "fpn_channels", "film_hidden_channels", "head_channels")]


def trained_checkpoint(network) -> dict:
    """The network's weights as CostmapModule.on_save_checkpoint leaves them in best.ckpt."""
    checkpoint = {
        "state_dict": {f"network.{k}": v for k, v in network.state_dict().items()},
        "optimizer_states": [{"state": {0: {"exp_avg": torch.ones(3)}}}],
    }  # must not travel
    strip_frozen_encoder(checkpoint, None if network.image_encoder is None else network.image_encoder.cache_key())
    return checkpoint


@pytest.fixture(scope="module")
def registry(tmp_path_factory):
    """Both variants logged into one store, in a train-like run each."""
    root = tmp_path_factory.mktemp("registry")
    cfg = compose(
        [
            "experiment=smoke",
            *[f"bev.{k}={v}" for k, v in SYNTHETIC_GRID.items()],
            *TINY,
            *TINY_ENCODER,
            f"tracking.uri=sqlite:///{root}/mlflow.db",
            f"tracking.artifact_root={root}/mlartifacts",
            "tracking.experiment=test",
        ]
    )
    networks, versions = {}, {}
    for seed, variant in enumerate(VARIANTS):
        torch.manual_seed(seed)
        network = instantiate(variant_config(cfg, variant)).eval()
        with stage_run(cfg, "train", run_name=f"train@{variant}"):
            versions[variant] = log_costmap_model(
                network, variant_config(cfg, variant), trained_checkpoint(network), variant
            )
        networks[variant] = network
    dataset = make_synthetic_dataset(root / "dataset", n_frames=3, points_per_frame=400, split_fractions=(1, 0, 0))
    return cfg, networks, versions, collate_frames([FrameSamples(ShardedDataset(dataset))[0]])


def test_each_variant_is_a_version_with_its_alias(registry):
    cfg, _, versions, _ = registry
    client = mlflow.MlflowClient(cfg.tracking.uri)
    for variant, logged in versions.items():
        version = client.get_model_version_by_alias(REGISTERED_MODEL, variant)
        assert str(version.version) == str(logged.version) and version.tags["variant"] == variant
        assert variant in version.aliases
    assert sorted(str(versions[v].version) for v in VARIANTS) == ["1", "2"]


def test_a_sweep_jobs_model_is_registered_without_moving_the_alias(registry):
    cfg, networks, versions, _ = registry
    client = mlflow.MlflowClient(cfg.tracking.uri)
    network = networks["full"]
    with stage_run(cfg, "train", run_name="train@full"):
        swept = log_costmap_model(
            network, variant_config(cfg, "full"), trained_checkpoint(network), "full", set_alias=False
        )
    assert swept.tags["variant"] == "full" and not swept.aliases
    # @full is still the pipeline's version, not the sweep job's
    assert str(client.get_model_version_by_alias(REGISTERED_MODEL, "full").version) == str(versions["full"].version)


def test_the_registered_model_predicts_the_networks_costmap_of_a_frame(registry):
    cfg, networks, _, batch = registry
    mlflow.set_tracking_uri(cfg.tracking.uri)
    for variant, network in networks.items():
        model = mlflow.pyfunc.load_model(f"models:/{REGISTERED_MODEL}@{variant}")
        inputs = {"points": batch.points.numpy(), "point_valid": batch.point_valid.numpy()}
        if network.image_encoder is not None:
            inputs["image"] = batch.image.numpy()
        predicted = model.predict(inputs)
        with torch.inference_mode():
            expected = network(batch.points, batch.point_valid, image=batch.image).numpy()
        assert predicted.dtype == np.float32 and predicted.shape == (1, *network.grid.shape)
        np.testing.assert_array_equal(predicted, expected)
        assert predicted.std() > 0  # a costmap, not a constant


def test_the_signature_names_the_batch_inputs_and_the_costmap(registry):
    cfg, networks, _, _ = registry
    mlflow.set_tracking_uri(cfg.tracking.uri)
    for variant, names in (
        ("full", ["points", "point_valid", "image"]),
        ("no_image_encoder", ["points", "point_valid"]),
    ):
        signature = mlflow.models.get_model_info(f"models:/{REGISTERED_MODEL}@{variant}").signature
        assert signature.inputs.input_names() == names
        (output,) = signature.outputs.inputs
        assert (output.name, output.type, output.shape) == (
            "costmap",
            np.dtype(np.float32),
            (-1, *networks[variant].grid.shape),
        )


def test_the_artifact_is_weights_only_and_loads_as_a_checkpoint(registry, tmp_path):
    cfg, networks, _, _ = registry
    mlflow.set_tracking_uri(cfg.tracking.uri)
    folder = mlflow.artifacts.download_artifacts(f"models:/{REGISTERED_MODEL}@full", dst_path=str(tmp_path))
    weights = tmp_path / folder / "artifacts" / WEIGHTS_FILE
    with safe_open(str(weights), framework="pt") as stored:
        keys = list(stored.keys())
        assert stored.metadata()["image_encoder_cache_key"] == networks["full"].image_encoder.cache_key()
    assert keys and all(k.startswith("network.") and not k.startswith("network.image_encoder.") for k in keys)
    network = load_network_weights(instantiate(variant_config(cfg, "full")), weights)  # the predict path's loader
    for name, value in networks["full"].state_dict().items():
        assert torch.equal(network.state_dict()[name], value), name
