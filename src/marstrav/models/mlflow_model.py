"""The trained costmap network as an MLflow model, registered as `marstrav-costmap`.

The logged model (pyfunc flavour) holds two artifacts:

    weights.safetensors   the network's weights alone (`models.weights`): no optimiser
                          state, no frozen image encoder (its cache key in the metadata)
    model_config.yaml     `models.<variant>` of the composed config, resolved

Loading rebuilds the network from the config, its frozen image encoder from the
encoder's own config (local files, as `marstrav predict` and evaluation do: never a
download), then loads the weights with `models.checkpoint.load_network_weights`, which
checks that the encoder is the one trained with. Each variant's latest version carries
the alias of the variant's name:

    model = mlflow.pyfunc.load_model("models:/marstrav-costmap@full")
    costmap = model.predict({"points": points, "point_valid": valid, "image": image})

Inputs are the network's batch inputs (`data.datamodule.CostmapBatch`): ``points``
(B, N, 6) float32 x, y, z [m] in base_link and r, g, b in [0, 1]; ``point_valid``
(B, N) bool, False on padding; ``image`` (B, 3, H, W) float32 RGB in [0, 1] (variants
with an image encoder only). Output: the costmap (B, H', W') float32 in [0, 1], row i
along x, on the BEV grid of the config.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import mlflow
import numpy as np
from omegaconf import DictConfig, OmegaConf

REGISTERED_MODEL = "marstrav-costmap"
MODEL_NAME = "model"  # the logged model's name in its training run
WEIGHTS, NETWORK_CONFIG = "weights", "model_config"  # artifact keys
WEIGHTS_FILE, CONFIG_FILE = "weights.safetensors", "model_config.yaml"
# What loading imports (the marstrav package itself must be installed: `pip install -e .`).
# Listed, not inferred: inference would load the model in a subprocess at every log.
RUNTIME_PACKAGES = (
    "mlflow",
    "torch",
    "torchvision",
    "lightning",
    "torchmetrics",
    "hydra-core",
    "omegaconf",
    "transformers",
    "safetensors",
    "numpy",
)


def model_signature(network) -> mlflow.models.ModelSignature:
    """Named tensor inputs as the network's batch inputs; output the (B, H', W') costmap."""
    from mlflow.types import Schema, TensorSpec

    from marstrav.models.costmap_net import POINT_FIELDS

    inputs = [
        TensorSpec(np.dtype(np.float32), (-1, -1, POINT_FIELDS), "points"),
        TensorSpec(np.dtype(bool), (-1, -1), "point_valid"),
    ]
    if network.image_encoder is not None:
        inputs.append(TensorSpec(np.dtype(np.float32), (-1, 3, -1, -1), "image"))
    outputs = [TensorSpec(np.dtype(np.float32), (-1, *network.grid.shape), "costmap")]
    return mlflow.models.ModelSignature(Schema(inputs), Schema(outputs))


def predict_batch(network, inputs: Mapping[str, np.ndarray]) -> np.ndarray:
    """The costmaps (B, H', W') float32 of a batch given as the signature's arrays."""
    import torch

    points = torch.as_tensor(np.asarray(inputs["points"], dtype=np.float32))
    point_valid = torch.as_tensor(np.asarray(inputs["point_valid"], dtype=bool))
    image = None
    if network.image_encoder is not None:
        image = torch.as_tensor(np.asarray(inputs["image"], dtype=np.float32))
    with torch.inference_mode():
        return network(points, point_valid, image=image).numpy().astype(np.float32)


class CostmapModel(mlflow.pyfunc.PythonModel):
    """pyfunc: the network from the model's artifacts, a batch in, costmaps out."""

    def load_context(self, context) -> None:
        self.network = load_logged_network(context.artifacts[NETWORK_CONFIG], context.artifacts[WEIGHTS])

    def predict(self, context, model_input, params=None) -> np.ndarray:
        return predict_batch(self.network, model_input)


def load_logged_network(config_file: str | Path, weights_file: str | Path):
    """The CostmapNet of a logged model's two artifacts, in eval mode."""
    from hydra.utils import instantiate

    from marstrav.models.checkpoint import load_network_weights

    return load_network_weights(instantiate(OmegaConf.load(config_file)), Path(weights_file)).eval()


def _requirements() -> list[str]:
    pins = []
    for name in RUNTIME_PACKAGES:
        try:
            pins.append(f"{name}=={version(name)}")
        except PackageNotFoundError:
            pins.append(name)
    return pins


def log_costmap_model(
    network, network_config: DictConfig | Mapping, checkpoint: dict, variant: str, set_alias: bool = True
):
    """Logs the network into the active run and registers it; returns the ModelVersion.

    network: the CostmapNet (for the signature); network_config: the `models.<variant>`
    node it was built from; checkpoint: its weights as a training checkpoint holds them
    (``state_dict`` with ``network.*`` keys, the frozen encoder left out). The new
    version gets a `variant` tag and, with `set_alias`, the alias `variant` (moved from an
    older version); a sweep job's model (training in a Hydra multirun) sets none, so that
    `models:/marstrav-costmap@<variant>` stays the pipeline's model.
    """
    from marstrav.models.weights import write_weights

    if isinstance(network_config, DictConfig):  # resolved where it sits, inside the composed config
        network_config = OmegaConf.to_container(network_config, resolve=True)
    with tempfile.TemporaryDirectory(prefix="marstrav-model-") as tmp:
        weights = write_weights(checkpoint, Path(tmp) / WEIGHTS_FILE)
        config = Path(tmp) / CONFIG_FILE
        config.write_text(OmegaConf.to_yaml(OmegaConf.create(network_config)))
        info = mlflow.pyfunc.log_model(
            name=MODEL_NAME,
            python_model=CostmapModel(),
            artifacts={WEIGHTS: str(weights), NETWORK_CONFIG: str(config)},
            signature=model_signature(network),
            pip_requirements=_requirements(),
            metadata={"variant": variant},
            model_config={"variant": variant},
            registered_model_name=REGISTERED_MODEL,
        )
    client = mlflow.MlflowClient()
    number = str(info.registered_model_version)
    if set_alias:
        client.set_registered_model_alias(REGISTERED_MODEL, variant, number)
    client.set_model_version_tag(REGISTERED_MODEL, number, "variant", variant)
    return client.get_model_version(REGISTERED_MODEL, number)


def download_logged_model(model_uri: str, folder: str | Path) -> tuple[Path, Path, str | None]:
    """(weights file, config file, variant) of a logged model (`models:/...`, `runs:/...`),
    downloaded under `folder`."""
    from mlflow.models import Model

    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=model_uri, dst_path=str(folder)))
    variant = (Model.load(str(local)).metadata or {}).get("variant")
    return local / "artifacts" / WEIGHTS_FILE, local / "artifacts" / CONFIG_FILE, variant
