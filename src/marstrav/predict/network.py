"""The trained costmap network from a checkpoint, and one frame through it.

The network is built from the composed config (`model` with `variants.<variant>`, its image encoder
from the ``image_encoder`` group), then the checkpoint's weights are loaded with
`marstrav.models.checkpoint.load_network_weights`, as evaluation does. A checkpoint holds no
config: compose the one it was trained with (``experiment=smoke``, ``image_encoder=...``).
A frame goes through the training loader's own steps (`collate_frames`, `image_as_float`,
the point columns the network reads), so it meets the network as a dataset frame does.

``--model`` may also be an MLflow model URI (``models:/marstrav-costmap@full``,
``runs:/<run id>/model``): the logged model (`marstrav.models.mlflow_model`) is
downloaded, and its weights file and network config go the checkpoint's way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.errors import InputError

MLFLOW_URI_PREFIXES = ("runs:/", "models:/", "mlflow-artifacts:/")
DEFAULT_VARIANT = "full"


@dataclass(frozen=True)
class ModelSource:
    """What --model names: a checkpoint or weights file, and for an MLflow model the
    network config and variant it was logged with."""

    path: Path
    network_config: object = None  # None: the variant of the composed config
    variant: str | None = None
    uri: str | None = None

    def __str__(self) -> str:
        return self.uri or str(self.path)


def is_mlflow_uri(model: str) -> bool:
    return model.startswith(MLFLOW_URI_PREFIXES)


def mlflow_model(uri: str, cfg, folder: str | Path) -> ModelSource:
    """An MLflow model URI downloaded under `folder` from the tracking store of
    `tracking.tracking_uri(cfg)`; an unknown model or store is an InputError."""
    import mlflow
    from mlflow.exceptions import MlflowException
    from omegaconf import OmegaConf

    from marstrav.models.mlflow_model import download_logged_model
    from marstrav.tracking import tracking_uri

    store = tracking_uri(cfg)
    if store.startswith("sqlite:///") and not Path(store[len("sqlite:///") :]).is_file():
        raise InputError(uri, f"no MLflow store at {store} (set MLFLOW_TRACKING_URI or tracking.uri)")
    mlflow.set_tracking_uri(store)
    try:
        weights, config, variant = download_logged_model(uri, folder)
    except (MlflowException, OSError) as err:
        raise InputError(uri, f"cannot load the MLflow model from {store}: {_short(err)}") from None
    if not (weights.is_file() and config.is_file()):
        raise InputError(uri, f"not a costmap model: no {weights.name} and {config.name} among its artifacts")
    return ModelSource(weights, OmegaConf.load(config), variant, uri)


def checkpoint_path(model: str) -> Path:
    """--model as a checkpoint file; a missing file is an InputError."""
    path = Path(model)
    if not path.is_file():
        raise InputError(
            path,
            "checkpoint does not exist"
            if not path.is_dir()
            else "is a directory, not a checkpoint file (e.g. checkpoints/best.ckpt)",
        )
    return path


def checkpoint_variant(path: Path, variants, given: str | None, logged: str | None = None) -> str:
    """--variant, else the variant an MLflow model was logged as, else the variant folder
    of data/models/<variant>/checkpoints/X.ckpt, else full."""
    variants = list(variants)
    if given is not None:
        if given not in variants:
            raise InputError("--variant", f"{given!r} is not a configured variant (variants: {', '.join(variants)})")
        return given
    if logged is not None:
        return logged
    parent = path.resolve().parent
    folder = parent.parent.name if parent.name == "checkpoints" else parent.name
    return folder if folder in variants else DEFAULT_VARIANT


def _short(err: BaseException, limit: int = 240) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[:limit] + " ..."


def load_costmap_network(cfg, checkpoint: Path, variant: str, network_config=None):
    """The variant's CostmapNet with the checkpoint's weights, in eval mode.

    The network is `network_config` (a logged model's) when given, else
    the variant's config in the composed `cfg` (`models.variants.variant_config`).
    """
    from hydra.utils import instantiate

    from marstrav.models.checkpoint import load_network_weights
    from marstrav.models.variants import variant_config

    network = instantiate(variant_config(cfg, variant) if network_config is None else network_config)
    try:
        load_network_weights(network, checkpoint)
    except InputError:
        raise
    except (KeyError, ValueError, RuntimeError) as err:  # another shape, encoder or file layout
        cause = f"no {err} entry" if isinstance(err, KeyError) else _short(err)
        if network_config is not None:
            raise InputError(
                checkpoint, f"does not fit the {variant!r} network of its logged config ({cause})"
            ) from None
        raise InputError(
            checkpoint,
            f"does not fit the {variant!r} network of the composed config ({cause}); "
            "compose the config it was trained with (e.g. -- experiment=smoke "
            "image_encoder=...) or pick --variant",
        ) from None
    return network.eval()


def predict_costmap(network, points: np.ndarray, image: np.ndarray) -> np.ndarray:
    """(nx, ny) float32 predicted TC in [0, 1] of one frame.

    points (n, 7) as the dataset stores them (x, y, z in base_link, r, g, b, colour_valid);
    image (H, W, 3) uint8 as the dataset stores it (resized to dataset.image_hw).
    """
    import torch

    from marstrav.data.datamodule import NETWORK_POINT_FIELDS, Sample, collate_frames
    from marstrav.data.shards import image_as_float

    shape = network.grid.shape
    sample = Sample(
        np.asarray(points[:, :NETWORK_POINT_FIELDS], dtype=np.float32),
        image_as_float(image),
        np.zeros(shape, np.float32),
        np.zeros(shape, bool),
        None,
        False,
        0,
    )
    batch = collate_frames([sample])
    with torch.inference_mode():
        if network.image_encoder is None:
            costmap = network(batch.points, batch.point_valid)
        else:
            costmap = network(batch.points, batch.point_valid, image=batch.image)
    return costmap[0].numpy().astype(np.float32)
