"""The dataset format: exact round trip, byte-identical writes, clean failures."""

import json
import os

import numpy as np
import pytest
from scipy import ndimage

from marstrav.data.shards import FrameMeta, ShardedDataset, ShardWriter, index_grid
from marstrav.errors import InputError
from marstrav.testing.dataset import SYNTHETIC_GRID, make_synthetic_dataset

GRID = index_grid(SYNTHETIC_GRID)
IMAGE_HW = (6, 8)


def random_frames(n=5, seed=0):
    rng = np.random.default_rng(seed)
    splits = ["train", "val", "train", "test", "train"]
    for k in range(n):
        n_points = 0 if k == 1 else int(rng.integers(5, 40))  # frame 1: an empty cloud
        meta = FrameMeta(
            frame_id=f"f{k}",
            split=splits[k % 5],
            terrain="rocky",
            route_id=f"r{k}",
            base_route_id="r0",
            speed_mps=0.5,
            bag=f"bags/r{k}",
            stamp_ns=10**18 + k,
        )
        yield (
            meta,
            (
                rng.normal(size=(n_points, 7)).astype(np.float32),
                rng.integers(0, 256, (*IMAGE_HW, 3), dtype=np.uint8),
                rng.uniform(size=GRID.shape).astype(np.float32),
                rng.uniform(size=GRID.shape) > 0.5,
                rng.normal(size=7),
            ),
        )


def write(folder, frames, **kwargs):
    with ShardWriter(
        folder, SYNTHETIC_GRID, IMAGE_HW, "data/labels/normaliser.json", frames_per_shard=2, **kwargs
    ) as writer:
        for meta, arrays in frames:
            writer.append(meta, *arrays)
    return folder


def all_bytes(folder):
    return {
        os.path.relpath(os.path.join(d, f), folder): open(os.path.join(d, f), "rb").read()
        for d, _, files in os.walk(folder)
        for f in files
    }


def test_round_trip_is_exact_and_sharded_per_split(tmp_path):
    frames = list(random_frames())
    dataset = ShardedDataset(write(tmp_path / "ds", frames))
    assert len(dataset) == 5
    by_id = {dataset.frames[i]["frame_id"]: dataset[i] for i in range(len(dataset))}
    for meta, (points, image, label, mask, pose) in frames:
        got = by_id[meta.frame_id]
        assert got.meta == meta
        np.testing.assert_array_equal(got.points, points)
        np.testing.assert_array_equal(got.image, image)
        np.testing.assert_array_equal(got.label, label)
        np.testing.assert_array_equal(got.mask, mask)
        np.testing.assert_array_equal(got.pose, pose)
        assert got.points.dtype == np.float32 and got.pose.dtype == np.float64 and got.mask.dtype == bool
    assert by_id["f1"].points.shape == (0, 7)
    # train gets f0, f2, f4: two shards of 2 + 1 frames, in append order.
    train = ShardedDataset(tmp_path / "ds", "train")
    assert [f["frame_id"] for f in train.frames] == ["f0", "f2", "f4"]
    assert [(f["shard"], f["row"]) for f in train.frames] == [
        ("train_00000", 0),
        ("train_00000", 1),
        ("train_00001", 0),
    ]
    assert train.shard_names == ["train_00000", "train_00001"]
    offsets = np.load(tmp_path / "ds/shards/train_00000/point_offsets.npy")
    assert offsets.dtype == np.int64 and list(np.diff(offsets)) == [len(frames[0][1][0]), len(frames[2][1][0])]
    index = json.loads((tmp_path / "ds/index.json").read_text())
    assert index["label_shape"] == [20, 20] and index["image_hw"] == [6, 8]
    assert index["normaliser"] == "data/labels/normaliser.json"
    assert {k: index["frames"][0][k] for k in ("shard", "row", "n_points")} == {
        "shard": "train_00000",
        "row": 0,
        "n_points": len(frames[0][1][0]),
    }


def test_identical_input_writes_identical_bytes(tmp_path):
    first = all_bytes(write(tmp_path / "a", random_frames()))
    second = all_bytes(write(tmp_path / "b", random_frames()))
    assert first == second
    assert {"index.json", "shards/val_00000/points.npy", "shards/test_00000/pose.npy"} <= set(first)
    assert all_bytes(write(tmp_path / "c", random_frames(seed=1))) != first


def test_failed_write_leaves_nothing_and_rewrite_replaces(tmp_path):
    with pytest.raises(RuntimeError):
        with ShardWriter(tmp_path / "ds", SYNTHETIC_GRID, IMAGE_HW) as writer:
            meta, arrays = next(random_frames())
            writer.append(meta, *arrays)
            raise RuntimeError("builder crashed")
    assert list(tmp_path.iterdir()) == []
    write(tmp_path / "ds", random_frames())
    write(tmp_path / "ds", list(random_frames())[:2])
    assert len(ShardedDataset(tmp_path / "ds")) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_bad_frames_are_refused_with_the_frame_named(tmp_path):
    meta, (points, image, label, mask, pose) = next(random_frames())
    with ShardWriter(tmp_path / "ds", SYNTHETIC_GRID, IMAGE_HW) as writer:
        with pytest.raises(ValueError, match="frame 'f0'.*label/mask"):
            writer.append(meta, points, image, label[:-1], mask, pose)
        with pytest.raises(ValueError, match="non-finite"):
            writer.append(meta, points, image, np.full_like(label, np.nan), mask, pose)
        with pytest.raises(ValueError, match="points must be"):
            writer.append(meta, points[:, :6], image, label, mask, pose)
        writer.append(meta, points, image, label, mask, pose)
        with pytest.raises(ValueError, match="appended twice"):
            writer.append(meta, points, image, label, mask, pose)


def test_missing_or_foreign_dataset_folder_is_one_line_input_error(tmp_path):
    with pytest.raises(InputError) as missing:
        ShardedDataset(tmp_path / "nowhere")
    assert "nowhere" in str(missing.value) and "\n" not in str(missing.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no index.json"):
        ShardedDataset(tmp_path / "empty")
    write(tmp_path / "ds", random_frames())
    with pytest.raises(InputError, match="unknown split"):
        ShardedDataset(tmp_path / "ds", "training")


def test_synthetic_label_is_the_local_height_variation_of_the_points(tmp_path):
    folder = make_synthetic_dataset(tmp_path / "syn", n_frames=4, seed=3, points_per_frame=4000)
    assert all_bytes(folder) == all_bytes(
        make_synthetic_dataset(tmp_path / "again", n_frames=4, seed=3, points_per_frame=4000)
    )
    frame = ShardedDataset(folder)[0]
    # The label from the points alone: per-cell max/min z, then over 7 x 7 neighbours.
    i = np.floor((frame.points[:, 0] - GRID.x_min_m) / GRID.cell_size_m).astype(int)
    j = np.floor((frame.points[:, 1] - GRID.y_min_m) / GRID.cell_size_m).astype(int)
    high = np.full(GRID.shape, -np.inf)
    low = np.full(GRID.shape, np.inf)
    np.maximum.at(high, (i, j), frame.points[:, 2])
    np.minimum.at(low, (i, j), frame.points[:, 2])
    variation = ndimage.maximum_filter(high, 7) - ndimage.minimum_filter(low, 7)
    from_points = np.clip(variation / 0.3, 0, 1)
    assert np.corrcoef(from_points.ravel(), frame.label.ravel())[0, 1] > 0.9
    assert 0.2 < frame.mask.mean() < 1.0
