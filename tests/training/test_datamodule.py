"""DataModule: padding, seeded batches, sharding, resume position, embedding cache."""

import numpy as np
import pytest
import torch

from marstrav.data.datamodule import CostmapDataModule, EpochSampler, Sample, collate_frames
from marstrav.data.embedding_cache import write_embedding_cache
from marstrav.data.shards import FrameMeta, ShardedDataset, ShardWriter, image_as_float
from marstrav.errors import InputError
from marstrav.models.image_encoder import DinoV3ImageEncoder
from marstrav.testing.dataset import SYNTHETIC_GRID

AUGMENT = {
    "rotation_max_deg": 10.0,
    "translation_max_m": 0.3,
    "point_noise_std_m": 0.02,
    "image_noise_std": 0.05,
    "image_noise_prob": 0.5,
}


def tiny_encoder():
    return DinoV3ImageEncoder(
        hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, image_size_px=32
    )


def sample(n_points, index=0, embedding=None):
    points = np.arange(n_points * 6, dtype=np.float32).reshape(n_points, 6) + 1
    return Sample(
        points,
        np.full((4, 5, 3), 0.25, np.float32),
        np.full((20, 20), 0.1, np.float32),
        np.ones((20, 20), bool),
        embedding,
        embedding is not None,
        index,
    )


def test_collate_pads_clouds_to_the_largest_and_marks_padding():
    batch = collate_frames([sample(3, 0), sample(0, 1), sample(5, 2)])
    assert batch.points.shape == (3, 5, 6) and batch.points.dtype == torch.float32
    assert batch.point_valid.sum(dim=1).tolist() == [3, 0, 5]
    assert (batch.points[~batch.point_valid] == 0).all()
    np.testing.assert_array_equal(batch.points[2].numpy(), sample(5).points)
    assert batch.image.shape == (3, 3, 4, 5) and batch.label.shape == (3, 20, 20)
    assert batch.mask.dtype == torch.bool and batch.image_embedding is None
    assert batch.frame_index.tolist() == [0, 1, 2]
    empty = collate_frames([sample(0), sample(0)])
    assert empty.points.shape == (2, 1, 6) and not empty.point_valid.any()


def test_batches_come_from_the_shards_as_network_inputs(synthetic_dataset):
    datamodule = CostmapDataModule(synthetic_dataset, batch_size=4, seed=0)
    datamodule.setup()
    batch = next(iter(datamodule.val_dataloader()))
    frames = ShardedDataset(synthetic_dataset, "val")
    first = frames[0]
    n = len(first.points)
    np.testing.assert_array_equal(batch.points[0, :n].numpy(), first.points[:, :6])  # colour_valid dropped
    np.testing.assert_array_equal(batch.image[0].permute(1, 2, 0).numpy(), image_as_float(first.image))
    assert 0.0 <= batch.image.min() and batch.image.max() <= 1.0
    np.testing.assert_array_equal(batch.label[0].numpy(), first.label)


def test_train_batches_depend_only_on_seed_and_epoch(synthetic_dataset):
    def first_batch(seed, epoch, workers=0):
        dm = CostmapDataModule(synthetic_dataset, batch_size=4, seed=seed, augment=AUGMENT, num_workers=workers)
        dm.setup()
        loader = dm.train_dataloader()
        loader.sampler.set_epoch(epoch)
        return next(iter(loader))

    a, b = first_batch(0, 0), first_batch(0, 0, workers=2)
    assert torch.equal(a.points, b.points) and torch.equal(a.mask, b.mask) and torch.equal(a.image, b.image)
    assert not torch.equal(a.points, first_batch(0, 1).points)
    assert not torch.equal(a.points, first_batch(1, 0).points)


def test_epoch_sampler_shards_ranks_and_resumes():
    keys = [list(EpochSampler(10, True, seed=0, num_replicas=3, rank=r)) for r in range(3)]
    assert {len(k) for k in keys} == {4}  # padded to 12 by wrapping
    assert {i for k in keys for _, i in k} == set(range(10))
    sampler = EpochSampler(10, True, seed=0)
    sampler.set_epoch(2)
    order = list(sampler)
    sampler.resume(2, 4)
    sampler.set_epoch(2)  # Lightning sets the epoch again on resume: the skip survives
    assert list(sampler) == order[4:]
    assert list(sampler) == order  # and applies once
    assert list(EpochSampler(10, False, pad=False, num_replicas=3, rank=2)) == [(0, 2), (0, 5), (0, 8)]


def test_val_loader_keeps_every_stride_th_frame(synthetic_dataset):
    assert list(EpochSampler(10, False, pad=False, stride=3)) == [(0, 0), (0, 3), (0, 6), (0, 9)]
    dm = CostmapDataModule(synthetic_dataset, batch_size=1, val_frame_stride=2)
    dm.setup()
    n_val = len(dm.splits["val"])
    indices = [int(b.frame_index) for b in dm.val_dataloader()]
    assert indices == list(range(0, n_val, 2))
    with pytest.raises(ValueError, match="val_frame_stride"):
        CostmapDataModule(synthetic_dataset, val_frame_stride=0)


def test_train_loader_state_resumes_after_the_batches_done(synthetic_dataset):
    dm = CostmapDataModule(synthetic_dataset, batch_size=4, seed=0)
    dm.setup()
    loader = dm.train_dataloader()
    loader.sampler.set_epoch(1)
    full = [b.frame_index.tolist() for b in loader]
    iterator = iter(loader)
    next(iterator)
    state = loader.state_dict()
    assert state == {"epoch": 1, "batches_done": 1}
    fresh = dm.train_dataloader()
    fresh.load_state_dict(state)
    fresh.sampler.set_epoch(1)
    assert [b.frame_index.tolist() for b in fresh] == full[1:]


def test_cached_embeddings_serve_clean_images_only(synthetic_dataset, tmp_path):
    encoder = tiny_encoder()
    dm = CostmapDataModule(
        synthetic_dataset,
        batch_size=4,
        seed=0,
        image_encoder=encoder,
        embedding_cache_dir=tmp_path / "cache",
        augment={
            "rotation_max_deg": 0.0,
            "translation_max_m": 0.0,
            "point_noise_std_m": 0.0,
            "image_noise_std": 0.05,
            "image_noise_prob": 0.5,
        },
    )
    dm.prepare_data()
    dm.setup()
    folder = write_embedding_cache(synthetic_dataset, encoder, tmp_path / "cache")  # reused, not redone
    assert folder.parent.name == encoder.cache_key()
    val = next(iter(dm.val_dataloader()))
    assert val.embedding_valid.all()
    torch.testing.assert_close(val.image_embedding, encoder(val.image), atol=1e-5, rtol=1e-4)
    flags = torch.cat([b.embedding_valid for b in dm.train_dataloader()])
    assert 0 < flags.sum() < len(flags)  # about half the train images were noised


def test_missing_dataset_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        CostmapDataModule(tmp_path / "absent").prepare_data()


def test_too_few_train_frames_for_a_batch_is_an_input_error(synthetic_dataset):
    with pytest.raises(InputError, match="fewer than batch_size"):
        CostmapDataModule(synthetic_dataset, batch_size=64).setup()


def write_labelled(folder, frames):
    """frames: (split, label value, labelled cells) -> a dataset on the synthetic grid, no points."""
    with ShardWriter(folder, SYNTHETIC_GRID, (4, 4)) as writer:
        for k, (split, value, n_cells) in enumerate(frames):
            label = np.full((20, 20), 0.9, np.float32)  # unlabelled cells hold 0.9: they must not count
            mask = np.zeros((20, 20), bool)
            mask.flat[:n_cells] = True
            label[mask] = value
            meta = FrameMeta(
                frame_id=f"f{k}",
                split=split,
                terrain="plains",
                route_id=f"r{k}",
                base_route_id="r0",
                speed_mps=0.5,
                bag="bag",
                stamp_ns=k,
            )
            writer.append(
                meta,
                np.zeros((0, 7), np.float32),
                np.zeros((4, 4, 3), np.uint8),
                label,
                mask,
                np.array([0, 0, 0, 0, 0, 0, 1.0]),
            )
    return folder


def test_train_label_mean_pools_the_labelled_cells_of_the_train_split(tmp_path):
    # 3 cells at 0.1 and 1 cell at 0.5: (0.3 + 0.5) / 4 = 0.2 (frame means would give 0.3;
    # the val frame's 0.8 stays out)
    dataset = write_labelled(tmp_path / "ds", [("train", 0.1, 3), ("train", 0.5, 1), ("val", 0.8, 10)])
    assert CostmapDataModule(dataset).train_label_mean() == pytest.approx(0.2, abs=1e-7)
    unlabelled = write_labelled(tmp_path / "none", [("train", 0.1, 0), ("val", 0.8, 10)])
    with pytest.raises(InputError, match="no labelled cell"):
        CostmapDataModule(unlabelled).train_label_mean()
