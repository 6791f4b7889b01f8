"""Cached embeddings of the clean dataset images under the frozen image encoder.

Layout: ``<cache_root>/<encoder.cache_key()>/<dataset fingerprint[:16]>/``, holding
``meta.json`` and ``<shard>/embeddings.npy`` float32 (n_frames, d), row r for the
shard's frame r. The encoder's key covers its weights and preprocessing and the
dataset fingerprint covers every shard file, so a changed encoder or dataset gets a
new folder instead of a stale lookup. Only clean images are ever cached; augmented
or corrupted ones are encoded afresh by whoever changed them.
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch

from marstrav.data.shards import SHARDS_DIR, ShardedDataset, image_as_float
from marstrav.errors import InputError

log = logging.getLogger(__name__)
META_NAME = "meta.json"


def embedding_dir(cache_root: str | Path, encoder_key: str, dataset: ShardedDataset) -> Path:
    return Path(cache_root) / encoder_key / dataset.fingerprint()[:16]


def write_embedding_cache(
    dataset_folder: str | Path, encoder: torch.nn.Module, cache_root: str | Path, batch_size: int = 16
) -> Path:
    """Encodes every clean image of the dataset once; returns the cache folder.

    A folder that is already complete (its meta.json names this dataset) is reused.
    """
    dataset = ShardedDataset(dataset_folder)
    key = encoder.cache_key()
    folder = embedding_dir(cache_root, key, dataset)
    if (folder / META_NAME).is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for shard in dataset.shard_names:
            images = np.load(dataset.folder / SHARDS_DIR / shard / "images.npy", mmap_mode="r")
            out = tmp / shard
            out.mkdir()
            np.save(out / "embeddings.npy", _encode(encoder, images, batch_size), allow_pickle=False)
        meta = {
            "cache_key": key,
            "dataset_fingerprint": dataset.fingerprint(),
            "embedding_dim": int(encoder.embedding_dim),
            "pretrained": bool(encoder.pretrained),
        }
        (tmp / META_NAME).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        tmp.chmod(0o755)
        try:
            tmp.rename(folder)
        except OSError:  # another process finished the same cache first
            if not (folder / META_NAME).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("embedding cache: %d frames encoded into %s", len(dataset), folder)
    return folder


def load_embedding_cache(folder: str | Path, dataset: ShardedDataset) -> dict[str, np.ndarray]:
    """Memory-mapped embeddings per shard of `dataset`, checked against its fingerprint."""
    folder = Path(folder)
    meta_path = folder / META_NAME
    if not meta_path.is_file():
        raise InputError(folder, f"no {META_NAME}: not a complete embedding cache")
    meta = json.loads(meta_path.read_text())
    if meta["dataset_fingerprint"] != dataset.fingerprint():
        raise InputError(folder, "embedding cache was made from another dataset (fingerprint differs)")
    return {shard: np.load(folder / shard / "embeddings.npy", mmap_mode="r") for shard in dataset.shard_names}


@torch.no_grad()
def _encode(encoder: torch.nn.Module, images: np.ndarray, batch_size: int) -> np.ndarray:
    device = next(encoder.parameters()).device
    chunks = []
    for start in range(0, len(images), batch_size):
        batch = torch.from_numpy(image_as_float(images[start : start + batch_size])).permute(0, 3, 1, 2)
        chunks.append(encoder(batch.to(device)).float().cpu().numpy())
    dim = int(encoder.embedding_dim)
    return np.concatenate(chunks, axis=0) if chunks else np.zeros((0, dim), np.float32)
