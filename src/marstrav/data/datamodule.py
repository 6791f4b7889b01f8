"""Lightning DataModule over a sharded dataset: samples, collation, resumable loading.

Randomness never comes from a global RNG: the shuffle order of an epoch is drawn from
(seed, epoch) and a frame's augmentation from (seed, epoch, frame index). Batches are
therefore the same with any number of workers, on any rank layout, and after resuming
mid-epoch (the train loader saves how far into the epoch it got).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from marstrav.config_types import to_typed
from marstrav.data.augment import AugmentConfig, augment_frame
from marstrav.data.embedding_cache import embedding_dir, load_embedding_cache, write_embedding_cache
from marstrav.data.shards import ShardedDataset, image_as_float, read_index
from marstrav.errors import InputError

NETWORK_POINT_FIELDS = 6  # x, y, z, r, g, b: the stored colour_valid column is not a network input


@dataclass
class Sample:
    points: np.ndarray  # (n, 6) float32
    image: np.ndarray  # (H, W, 3) float32 in [0, 1]
    label: np.ndarray  # (nx, ny) float32
    mask: np.ndarray  # (nx, ny) bool
    embedding: np.ndarray | None  # (d,) cached clean-image embedding
    embedding_valid: bool  # the cached embedding describes this (unaugmented) image
    frame_index: int


@dataclass
class CostmapBatch:
    points: torch.Tensor  # (B, N, 6) float32, padded to the batch's largest cloud
    point_valid: torch.Tensor  # (B, N) bool, False on padding
    image: torch.Tensor  # (B, 3, H, W) float32 in [0, 1]
    label: torch.Tensor  # (B, nx, ny) float32
    mask: torch.Tensor  # (B, nx, ny) bool
    image_embedding: torch.Tensor | None  # (B, d) cached embeddings, or None
    embedding_valid: torch.Tensor | None  # (B,) bool: which cached rows may be used
    frame_index: torch.Tensor  # (B,) long, position in the split's dataset

    def __len__(self) -> int:
        return self.points.shape[0]


def collate_frames(samples: Sequence[Sample]) -> CostmapBatch:
    """Stacks samples; clouds are zero-padded to the largest (at least one slot)."""
    n_max = max([1] + [len(s.points) for s in samples])
    points = np.zeros((len(samples), n_max, NETWORK_POINT_FIELDS), np.float32)
    valid = np.zeros((len(samples), n_max), bool)
    for b, sample in enumerate(samples):
        points[b, : len(sample.points)] = sample.points
        valid[b, : len(sample.points)] = True
    cached = all(s.embedding is not None for s in samples)
    return CostmapBatch(
        points=torch.from_numpy(points),
        point_valid=torch.from_numpy(valid),
        image=torch.from_numpy(np.stack([s.image for s in samples])).permute(0, 3, 1, 2).contiguous(),
        label=torch.from_numpy(np.stack([s.label for s in samples])),
        mask=torch.from_numpy(np.stack([s.mask for s in samples])),
        image_embedding=torch.from_numpy(np.stack([s.embedding for s in samples])) if cached else None,
        embedding_valid=torch.tensor([s.embedding_valid for s in samples]) if cached else None,
        frame_index=torch.tensor([s.frame_index for s in samples], dtype=torch.long),
    )


class FrameSamples(Dataset):
    """Frames of one split as Samples; keys are (epoch, index) from EpochSampler."""

    def __init__(
        self,
        frames: ShardedDataset,
        augment: AugmentConfig | None = None,
        seed: int = 0,
        embeddings: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        self.frames = frames
        self.augment = augment
        self.seed = seed
        self.embeddings = embeddings

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, key: int | tuple[int, int]) -> Sample:
        epoch, index = key if isinstance(key, tuple) else (0, key)
        frame = self.frames[index]
        points = np.array(frame.points[:, :NETWORK_POINT_FIELDS])
        image, label, mask = image_as_float(frame.image), np.array(frame.label), np.array(frame.mask)
        image_augmented = False
        if self.augment is not None:
            rng = np.random.default_rng((self.seed, epoch, index))
            moved = augment_frame(points, image, label, mask, self.frames.grid, self.augment, rng)
            points, image, label, mask = moved.points, moved.image, moved.label, moved.mask
            image_augmented = moved.image_augmented
        embedding = None if self.embeddings is None else np.array(self.embeddings[frame.shard][frame.row])
        return Sample(points, image, label, mask, embedding, embedding is not None and not image_augmented, index)


class EpochSampler(Sampler):
    """Yields (epoch, index) keys: a (seed, epoch) permutation, this rank's share of it.

    With `pad` the order is padded by wrapping so every rank gets the same count (as
    DistributedSampler does). Unshuffled, `stride` keeps every stride-th item.
    `resume(epoch, n)` makes that epoch's next pass start after its first n keys.
    """

    def __init__(
        self,
        n_items: int,
        shuffle: bool,
        seed: int = 0,
        num_replicas: int = 1,
        rank: int = 0,
        pad: bool = True,
        stride: int = 1,
    ) -> None:
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        self.n_items, self.shuffle, self.seed, self.stride = n_items, shuffle, seed, stride
        self.num_replicas, self.rank, self.pad = num_replicas, rank, pad
        self.epoch = 0
        self.start = 0  # keys to skip at the next pass (resume mid-epoch)

    def set_epoch(self, epoch: int) -> None:
        if epoch != self.epoch:
            self.start = 0
        self.epoch = epoch

    def resume(self, epoch: int, n_done: int) -> None:
        self.epoch, self.start = epoch, n_done

    def _keys(self) -> np.ndarray:
        order = (
            np.random.default_rng((self.seed, self.epoch)).permutation(self.n_items)
            if self.shuffle
            else np.arange(0, self.n_items, self.stride)
        )
        if self.pad and self.n_items and len(order) % self.num_replicas:
            order = np.resize(order, len(order) + self.num_replicas - len(order) % self.num_replicas)
        return order[self.rank :: self.num_replicas]

    def __iter__(self):
        start, self.start = self.start, 0
        return iter([(self.epoch, int(i)) for i in self._keys()[start:]])

    def __len__(self) -> int:
        return len(self._keys())


class ResumableLoader(DataLoader):
    """A DataLoader whose position inside an epoch is saved in Lightning checkpoints.

    Lightning calls `state_dict()` when it checkpoints and `load_state_dict()` on
    resume; the loader then skips the batches the interrupted run already trained on.
    """

    def __iter__(self):
        self._batches_done = self.sampler.start // self.batch_size
        for batch in super().__iter__():
            self._batches_done += 1
            yield batch

    def state_dict(self) -> dict:
        return {"epoch": self.sampler.epoch, "batches_done": getattr(self, "_batches_done", 0)}

    def load_state_dict(self, state: Mapping) -> None:
        self.sampler.resume(int(state["epoch"]), int(state["batches_done"]) * self.batch_size)


class CostmapDataModule(L.LightningDataModule):
    """Train / val / test loaders over `dataset_dir` (the dataset stage's output).

    With `image_encoder` and `embedding_cache_dir` given, `prepare_data` (rank 0)
    encodes the clean images once and the loaders carry the cached embeddings; frames
    whose image was augmented are flagged so the model encodes them afresh.
    """

    def __init__(
        self,
        dataset_dir: str | Path,
        batch_size: int = 4,
        num_workers: int = 0,
        seed: int = 0,
        augment: AugmentConfig | None = None,
        embedding_cache_dir: str | Path | None = None,
        image_encoder: torch.nn.Module | None = None,
        pin_memory: bool = False,
        val_frame_stride: int = 1,
    ) -> None:
        super().__init__()
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if val_frame_stride < 1:
            raise ValueError(f"val_frame_stride must be >= 1, got {val_frame_stride}")
        # Consecutive frames of a route overlap most of their BEV cells: every k-th
        # frame validates nearly as well, k times faster.
        self.val_frame_stride = val_frame_stride
        self.dataset_dir = Path(dataset_dir)
        self.batch_size, self.num_workers, self.seed, self.pin_memory = batch_size, num_workers, seed, pin_memory
        # Built by hydra's instantiate from conf/datamodule, which hands ``${train.augment}``
        # over as a config node: typed here, once (None: no augmentation).
        self.augment = None if augment is None else to_typed(augment, AugmentConfig, "train.augment")
        self.embedding_cache_dir = None if embedding_cache_dir is None else Path(embedding_cache_dir)
        self.image_encoder = image_encoder
        self.splits: dict[str, FrameSamples] = {}

    @property
    def uses_embedding_cache(self) -> bool:
        return self.image_encoder is not None and self.embedding_cache_dir is not None

    def fingerprint(self) -> str:
        """The dataset's hash (the input-data tag of a training run)."""
        read_index(self.dataset_dir)
        return ShardedDataset(self.dataset_dir).fingerprint()

    def train_label_mean(self) -> float:
        """Mean label over the labelled cells of the stored train split (no augmentation).

        The best constant prediction under the Huber loss's quadratic zone; the
        training starts the network there. Summed in float64, frame by frame, so it is
        the same number on every machine.
        """
        frames = ShardedDataset(self.dataset_dir, "train")
        total, cells = 0.0, 0
        for index in range(len(frames)):
            frame = frames[index]
            labelled = np.asarray(frame.label, dtype=np.float64)[np.asarray(frame.mask, dtype=bool)]
            total += float(labelled.sum())
            cells += labelled.size
        if cells == 0:
            raise InputError(self.dataset_dir, "train split has no labelled cell (nothing to learn from)")
        return total / cells

    def prepare_data(self) -> None:
        read_index(self.dataset_dir)
        if self.uses_embedding_cache:
            write_embedding_cache(self.dataset_dir, self.image_encoder, self.embedding_cache_dir)

    def setup(self, stage: str | None = None) -> None:
        if self.splits:
            return
        embeddings_folder = None
        if self.uses_embedding_cache:
            everything = ShardedDataset(self.dataset_dir)
            embeddings_folder = embedding_dir(self.embedding_cache_dir, self.image_encoder.cache_key(), everything)
        for split in ("train", "val", "test"):
            frames = ShardedDataset(self.dataset_dir, split)
            cache = None if embeddings_folder is None else load_embedding_cache(embeddings_folder, frames)
            augment = self.augment if split == "train" else None
            self.splits[split] = FrameSamples(frames, augment, self.seed, cache)
        n_train = len(self.splits["train"])
        if n_train < self.batch_size:
            raise InputError(
                self.dataset_dir,
                f"train split has {n_train} frames, fewer than batch_size "
                f"{self.batch_size} (no full batch to train on)",
            )
        if len(self.splits["val"]) == 0:
            raise InputError(self.dataset_dir, "val split is empty (validation MAE drives early stopping)")

    def train_dataloader(self) -> ResumableLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> ResumableLoader:
        return self._loader("val", shuffle=False, stride=self.val_frame_stride)

    def test_dataloader(self) -> ResumableLoader:
        return self._loader("test", shuffle=False)

    def _loader(self, split: str, shuffle: bool, stride: int = 1) -> ResumableLoader:
        samples = self.splits[split]
        world, rank = (1, 0) if self.trainer is None else (self.trainer.world_size, self.trainer.global_rank)
        # Training pads so every rank steps equally; evaluation sees each frame once.
        sampler = EpochSampler(len(samples), shuffle, self.seed, world, rank, pad=shuffle, stride=stride)
        return ResumableLoader(
            samples,
            batch_size=self.batch_size,
            sampler=sampler,
            drop_last=shuffle,
            collate_fn=collate_frames,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            pin_memory=self.pin_memory,
        )
