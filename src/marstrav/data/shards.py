"""The dataset format: `index.json` plus memory-mappable `.npy` shards.

A dataset folder::

    index.json                 dataset fields + one entry per frame (see below)
    shards/<split>_<k:05d>/    frames of one split, in append order
        points.npy        float32 (total_points, 7): x, y, z [m, base_link], r, g, b [0, 1],
                          colour_valid (1.0 inside the camera, else 0.0 with r = g = b = 0)
        point_offsets.npy int64 (n_frames + 1,): frame f owns rows offsets[f]:offsets[f+1]
        images.npy        uint8 (n_frames, H, W, 3) RGB
        label.npy         float32 (n_frames, nx, ny) TC in [0, 1]; label[f, i, j] is the cell
                          at x = x_min + (i + 0.5) cell, y = y_min + (j + 0.5) cell
        mask.npy          bool (n_frames, nx, ny): True where the label is supported
        pose.npy          float64 (n_frames, 7): x, y, z [m], qx, qy, qz, qw of base_link in world

`index.json` holds `format_version`, `bev_grid` (x/y extent and cell size, m),
`label_shape` [nx, ny], `image_hw` [H, W], `normaliser` (path of the TC normaliser or
null), `point_fields`, `frames_per_shard`, `metadata` (the builder's provenance),
`shards` (name, split, n_frames, n_points, sha256 of each file) and `frames` (frame_id,
split, terrain, route_id, base_route_id, speed_mps, bag, stamp_ns, shard, row, n_points).
The index carries every file's hash, so its own hash fingerprints the whole dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from marstrav.errors import InputError
from marstrav.io.manifest import SPLITS
from marstrav.labels.bev import BevGrid

FORMAT_VERSION = 1
INDEX_NAME = "index.json"
SHARDS_DIR = "shards"
POINT_FIELDS = ("x_m", "y_m", "z_m", "r", "g", "b", "colour_valid")
SHARD_FILES = ("points.npy", "point_offsets.npy", "images.npy", "label.npy", "mask.npy", "pose.npy")


@dataclass(frozen=True)
class FrameMeta:
    """What the dataset builder knows about a frame besides its arrays."""

    frame_id: str
    split: str
    terrain: str
    route_id: str
    base_route_id: str
    speed_mps: float
    bag: str
    stamp_ns: int


@dataclass(frozen=True)
class Frame:
    """One frame as read back; arrays are read-only views into the shard files."""

    points: np.ndarray  # (n, 7) float32, POINT_FIELDS
    image: np.ndarray  # (H, W, 3) uint8
    label: np.ndarray  # (nx, ny) float32
    mask: np.ndarray  # (nx, ny) bool
    pose: np.ndarray  # (7,) float64
    meta: FrameMeta
    shard: str
    row: int


def _frame_meta(entry: Mapping) -> FrameMeta:
    return FrameMeta(**{f.name: entry[f.name] for f in fields(FrameMeta)})


# index.json records the grid's x/y extent and cell size, not its z limits: readers have
# always taken conf/bev's +-3 m (BevGrid's former defaults). Recording them is issue #13's
# "the network's grid is the dataset's grid", a format change of its own.
INDEX_Z_LIMITS_M = {"z_min_m": -3.0, "z_max_m": 3.0}


def index_grid(bev_grid: Mapping[str, float]) -> BevGrid:
    """The BEV grid of an index.json ``bev_grid`` entry (or a mapping with the same keys)."""
    return BevGrid(**{**INDEX_Z_LIMITS_M, **{k: float(v) for k, v in bev_grid.items()}})


class ShardWriter:
    """Appends frames, writes a shard per split every `frames_per_shard` frames.

    Everything goes to a temporary folder beside `folder`, renamed to `folder` by
    `close()`; an exception inside ``with ShardWriter(...)`` leaves nothing behind.
    Identical input gives byte-identical files.
    """

    def __init__(
        self,
        folder: str | Path,
        bev_grid: Mapping[str, float],
        image_hw: Sequence[int],
        normaliser_path: str | None = None,
        frames_per_shard: int = 256,
        metadata: Mapping | None = None,
    ) -> None:
        if frames_per_shard < 1:
            raise ValueError(f"frames_per_shard must be >= 1, got {frames_per_shard}")
        self.folder = Path(folder)
        self.grid = index_grid(bev_grid)
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        self.frames_per_shard = frames_per_shard
        self._header = {
            "format_version": FORMAT_VERSION,
            "bev_grid": {k: float(bev_grid[k]) for k in ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "cell_size_m")},
            "label_shape": list(self.grid.shape),
            "image_hw": list(self.image_hw),
            "normaliser": None if normaliser_path is None else str(normaliser_path),
            "point_fields": list(POINT_FIELDS),
            "frames_per_shard": frames_per_shard,
            "metadata": dict(metadata or {}),
        }
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.folder.name}.", dir=self.folder.parent))
        self._tmp.chmod(0o755)  # mkdtemp makes it private; the dataset is not
        self._pending: dict[str, list[tuple]] = {}
        self._shard_count: dict[str, int] = {}
        self._frames: list[dict] = []
        self._shards: list[dict] = []
        self._ids: set[str] = set()

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def append(
        self,
        meta: FrameMeta,
        points: np.ndarray,
        image: np.ndarray,
        label: np.ndarray,
        mask: np.ndarray,
        pose: np.ndarray,
    ) -> None:
        arrays = self._checked(meta, points, image, label, mask, pose)
        self._ids.add(meta.frame_id)
        pending = self._pending.setdefault(meta.split, [])
        self._frames.append(
            {
                **asdict(meta),
                "shard": self._shard_name(meta.split),
                "row": len(pending),
                "n_points": int(len(arrays[0])),
            }
        )
        pending.append(arrays)
        if len(pending) == self.frames_per_shard:
            self._flush(meta.split)

    def close(self) -> Path:
        """Writes the last shards and the index, then renames into place."""
        for split in sorted(self._pending, key=SPLITS.index):
            if self._pending[split]:
                self._flush(split)
        index = {**self._header, "shards": self._shards, "frames": self._frames}
        (self._tmp / INDEX_NAME).write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
        _replace_folder(self._tmp, self.folder)
        return self.folder

    def abort(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)

    def _shard_name(self, split: str) -> str:
        return f"{split}_{self._shard_count.get(split, 0):05d}"

    def _checked(self, meta, points, image, label, mask, pose) -> tuple[np.ndarray, ...]:
        where = f"frame {meta.frame_id!r}"
        if meta.split not in SPLITS:
            raise ValueError(f"{where}: split {meta.split!r} is not one of {SPLITS}")
        if meta.frame_id in self._ids:
            raise ValueError(f"{where}: frame_id appended twice")
        points = np.asarray(points, dtype=np.float32)
        if points.size == 0:  # an empty cloud is a valid frame
            points = points.reshape(0, len(POINT_FIELDS))
        if points.ndim != 2 or points.shape[1] != len(POINT_FIELDS):
            raise ValueError(f"{where}: points must be (n, 7) {POINT_FIELDS}, got {points.shape}")
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.shape != (*self.image_hw, 3):
            raise ValueError(f"{where}: image must be uint8 {(*self.image_hw, 3)}, got {image.dtype} {image.shape}")
        label = np.asarray(label, dtype=np.float32)
        mask = np.asarray(mask)
        if label.shape != self.grid.shape or mask.shape != self.grid.shape or mask.dtype != np.bool_:
            raise ValueError(
                f"{where}: label/mask must be {self.grid.shape} float/bool, got "
                f"{label.shape} and {mask.shape} {mask.dtype}"
            )
        if not np.isfinite(label).all():
            raise ValueError(f"{where}: label has non-finite values (unlabelled cells hold 0)")
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (7,) or not np.isfinite(pose).all():
            raise ValueError(f"{where}: pose must be 7 finite numbers x, y, z, qx, qy, qz, qw")
        return points, image, label, mask, pose

    def _flush(self, split: str) -> None:
        name = self._shard_name(split)
        frames = self._pending.pop(split)
        points, images, labels, masks, poses = zip(*frames)
        offsets = np.concatenate([[0], np.cumsum([len(p) for p in points])]).astype(np.int64)
        arrays = {
            "points.npy": np.concatenate(points, axis=0).astype(np.float32),
            "point_offsets.npy": offsets,
            "images.npy": np.stack(images),
            "label.npy": np.stack(labels),
            "mask.npy": np.stack(masks),
            "pose.npy": np.stack(poses),
        }
        shard_dir = self._tmp / SHARDS_DIR / name
        shard_dir.mkdir(parents=True)
        hashes = {}
        for file_name, array in arrays.items():
            np.save(shard_dir / file_name, array, allow_pickle=False)
            hashes[file_name] = _sha256(shard_dir / file_name)
        self._shards.append(
            {"name": name, "split": split, "n_frames": len(frames), "n_points": int(offsets[-1]), "sha256": hashes}
        )
        self._shard_count[split] = self._shard_count.get(split, 0) + 1


class ShardedDataset:
    """Reads a dataset folder; `split` keeps only those frames (None: all).

    Shards are opened lazily with ``np.load(mmap_mode='r')``, so the dataset pickles
    cheaply into DataLoader workers and reads only the frames it is asked for.
    """

    def __init__(self, folder: str | Path, split: str | Sequence[str] | None = None) -> None:
        self.folder = Path(folder)
        self.index = read_index(self.folder)
        splits = SPLITS if split is None else ((split,) if isinstance(split, str) else tuple(split))
        unknown = set(splits) - set(SPLITS)
        if unknown:
            raise InputError(self.folder, f"unknown split(s) {sorted(unknown)}; known: {SPLITS}")
        self.splits = splits
        self.frames = [entry for entry in self.index["frames"] if entry["split"] in splits]
        self.grid = index_grid(self.index["bev_grid"])
        self.image_hw = tuple(self.index["image_hw"])
        self._open: dict[str, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> Frame:
        entry = self.frames[index]
        shard, row = entry["shard"], entry["row"]
        arrays = self._shard(shard)
        start, stop = arrays["point_offsets.npy"][row : row + 2]
        return Frame(
            points=arrays["points.npy"][start:stop],
            image=arrays["images.npy"][row],
            label=arrays["label.npy"][row],
            mask=arrays["mask.npy"][row],
            pose=arrays["pose.npy"][row],
            meta=_frame_meta(entry),
            shard=shard,
            row=row,
        )

    def __getstate__(self) -> dict:
        # Memory maps do not travel to worker processes; each one reopens its own.
        return {**self.__dict__, "_open": {}}

    @property
    def shard_names(self) -> list[str]:
        return [s["name"] for s in self.index["shards"] if s["split"] in self.splits]

    def fingerprint(self) -> str:
        """SHA-256 of index.json (which holds every shard file's SHA-256)."""
        return _sha256(self.folder / INDEX_NAME)

    def _shard(self, name: str) -> dict[str, np.ndarray]:
        if name not in self._open:
            shard_dir = self.folder / SHARDS_DIR / name
            try:
                self._open[name] = {f: np.load(shard_dir / f, mmap_mode="r") for f in SHARD_FILES}
            except (OSError, ValueError) as error:
                raise InputError(shard_dir, f"cannot read shard ({error})") from error
        return self._open[name]


def image_as_float(image: np.ndarray) -> np.ndarray:
    """uint8 RGB (..., H, W, 3) -> float32 in [0, 1]: the one conversion everyone uses."""
    return np.asarray(image, dtype=np.float32) / np.float32(255.0)


def read_index(folder: Path) -> dict:
    """The parsed index.json of a dataset folder, or an InputError naming what is wrong."""
    path = folder / INDEX_NAME
    if not folder.is_dir():
        raise InputError(folder, "dataset folder does not exist (run the dataset stage first)")
    if not path.is_file():
        raise InputError(folder, f"no {INDEX_NAME}: not a marstrav dataset folder")
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise InputError(path, f"not valid JSON ({error})") from error
    if index.get("format_version") != FORMAT_VERSION:
        raise InputError(path, f"format_version {index.get('format_version')!r}, expected {FORMAT_VERSION}")
    return index


def _replace_folder(new: Path, target: Path) -> None:
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        target.rename(old)
    new.rename(target)
    if old is not None:
        shutil.rmtree(old)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
