"""The trained costmap network from a checkpoint, and one frame through it.

The network is built from the composed config (``models.<variant>``, its image encoder
from the ``image_encoder`` group), then the checkpoint's weights are loaded with
`marstrav.training.load_network_weights`, as evaluation does. A checkpoint holds no
config: compose the one it was trained with (``experiment=smoke``, ``image_encoder=...``).
A frame goes through the training loader's own steps (`collate_frames`, `image_as_float`,
the point columns the network reads), so it meets the network as a dataset frame does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from marstrav.errors import InputError

# MLflow model URIs (a later item): refused with a pointer to the checkpoint path instead.
MLFLOW_URI_PREFIXES = ("runs:/", "models:/", "mlflow-artifacts:", "mlflow:")
DEFAULT_VARIANT = "full"


def checkpoint_path(model: str) -> Path:
    """--model as a checkpoint file; an MLflow URI or a missing file is an InputError."""
    if model.startswith(MLFLOW_URI_PREFIXES):
        raise InputError(model, "MLflow model URIs are not supported yet; pass a checkpoint file "
                                "(data/models/<variant>/checkpoints/best.ckpt)")
    path = Path(model)
    if not path.is_file():
        raise InputError(path, "checkpoint does not exist" if not path.is_dir() else
                         "is a directory, not a checkpoint file (e.g. checkpoints/best.ckpt)")
    return path


def checkpoint_variant(path: Path, variants, given: str | None) -> str:
    """--variant, else the variant folder of data/models/<variant>/checkpoints/X.ckpt, else full."""
    variants = list(variants)
    if given is not None:
        if given not in variants:
            raise InputError("--variant", f"{given!r} is not a configured variant (models: {', '.join(variants)})")
        return given
    parent = path.resolve().parent
    folder = parent.parent.name if parent.name == "checkpoints" else parent.name
    return folder if folder in variants else DEFAULT_VARIANT


def _short(err: BaseException, limit: int = 240) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[:limit] + " ..."


def load_costmap_network(cfg, checkpoint: Path, variant: str):
    """The variant's CostmapNet with the checkpoint's weights, in eval mode."""
    from hydra.utils import instantiate

    from marstrav.training import load_network_weights

    network = instantiate(cfg.models[variant])
    try:
        load_network_weights(network, checkpoint)
    except InputError:
        raise
    except (KeyError, ValueError, RuntimeError) as err:  # another shape, encoder or file layout
        cause = f"no {err} entry" if isinstance(err, KeyError) else _short(err)
        raise InputError(checkpoint, f"does not fit the {variant!r} network of the composed config ({cause}); "
                                     "compose the config it was trained with (e.g. -- experiment=smoke "
                                     "image_encoder=...) or pick --variant") from None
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
    sample = Sample(np.asarray(points[:, :NETWORK_POINT_FIELDS], dtype=np.float32), image_as_float(image),
                    np.zeros(shape, np.float32), np.zeros(shape, bool), None, False, 0)
    batch = collate_frames([sample])
    with torch.inference_mode():
        if network.image_encoder is None:
            costmap = network(batch.points, batch.point_valid)
        else:
            costmap = network(batch.points, batch.point_valid, image=batch.image)
    return costmap[0].numpy().astype(np.float32)
