"""Where the evaluate stage's time goes, and its rows before/after sharing work, per frame.

    .venv/bin/python -m marstrav.evaluation.benchmark [--frames 16] [--rounds 3] [--threads 2]
                                                       [--out reports/benchmarks/evaluate.json]

A synthetic test split built as the tests build theirs (`make_synthetic_dataset`), on
the default BEV grid (100 x 100 at 0.2 m), 240 x 320 images and 2,300 points a frame
(the default dataset's mean); the three variants of conf/ (`models.*`, random init).
Clean embeddings are precomputed, as the stage reads them from the cache.

"before" is the straightforward computation (every row its own forward, under
no_grad); "after" is `stage.predict_rows`. They alternate batch by batch with the same
corruption seed for `--rounds` passes after a warm-up; the ratios are the figures to
quote on a shared machine. Each part is timed alone, the best of `--rounds` passes.
Run it with OMP_WAIT_POLICY=PASSIVE, as pipelines/evaluate.py sets it, to time what the
stage does (with torch's default, spinning OpenMP threads, a busy machine can make 2
threads several times slower than 1).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate

from marstrav.config import compose
from marstrav.config_types import to_typed
from marstrav.data.datamodule import FrameSamples, collate_frames
from marstrav.data.shards import ShardedDataset
from marstrav.evaluation.baselines import GeometricCostmap, predict_batch
from marstrav.evaluation.corruptions import Corruption, apply_corruption
from marstrav.evaluation.metrics import observed_masks
from marstrav.evaluation.stage import (
    BASELINES,
    TEST_TIME_ROWS,
    TRAINED_ROWS,
    RowAccumulators,
    bev_features,
    decode,
    predict_rows,
)
from marstrav.io.files import write_json
from marstrav.models.variants import variant_config
from marstrav.testing.dataset import make_synthetic_dataset

POINTS_PER_FRAME = 2300  # reports/metrics/dataset.json, default experiment: mean 2,330
IMAGE_HW = (240, 320)


@torch.no_grad()
def straightforward_rows(batch, networks: dict, corruption: Corruption, rng: np.random.Generator) -> dict:
    """The evaluate stage's rows as it computed them before sharing work: one forward per row."""
    full = networks["full"]
    clean = batch.image_embedding
    out = {
        "full": full(batch.points, batch.point_valid, image_embedding=clean),
        "no_color": networks["no_color"](batch.points, batch.point_valid, image_embedding=clean),
        "no_image_encoder": networks["no_image_encoder"](batch.points, batch.point_valid),
    }
    for name in TEST_TIME_ROWS:
        inputs = apply_corruption(name, batch.points, batch.point_valid, batch.image, rng, corruption)
        if inputs.image_changed:
            out[name] = full(inputs.points, inputs.point_valid, image=inputs.image)
        else:
            out[name] = full(inputs.points, inputs.point_valid, image_embedding=clean)
    return {k: v.numpy() for k, v in out.items()}


def _best_s(fn: Callable[[], object], rounds: int) -> float:
    fn()  # warm-up: oneDNN primitives, allocator
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def synthetic_split(folder: Path, n_test: int, grid) -> tuple[ShardedDataset, ShardedDataset]:
    bev = {k: float(grid[k]) for k in ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "cell_size_m")}
    make_synthetic_dataset(
        folder,
        n_frames=2 * n_test,
        grid=bev,
        image_hw=IMAGE_HW,
        points_per_frame=POINTS_PER_FRAME,
        split_fractions=(0.5, 0.0, 0.5),
        frames_per_shard=256,
    )
    return ShardedDataset(folder, "train"), ShardedDataset(folder, "test")


def run(n_frames: int, batch_size: int, rounds: int, threads: int | None) -> dict:
    if threads is not None:
        torch.set_num_threads(threads)
    cfg = compose([])
    torch.manual_seed(0)
    networks = {v: instantiate(variant_config(cfg, v)).eval() for v in TRAINED_ROWS}
    full = networks["full"]
    with tempfile.TemporaryDirectory() as tmp:
        train, test = synthetic_split(Path(tmp) / "dataset", n_frames, cfg.bev)
        samples = FrameSamples(test)
        batches = [
            collate_frames([samples[i] for i in range(s, min(s + batch_size, len(samples)))])
            for s in range(0, len(samples), batch_size)
        ]
        with torch.no_grad():
            for batch in batches:  # the stage reads these from the embedding cache
                batch.image_embedding = full.encode_image(batch.image)
        geometric = GeometricCostmap(train.grid).fit(train)
        n = len(samples)

        def per_frame_ms(fn: Callable[[object], object]) -> float:
            return 1000 * _best_s(lambda: [fn(b) for b in batches], rounds) / n

        parts = {"read + collate": per_frame_ms(lambda b: collate_frames([samples[int(i)] for i in b.frame_index]))}
        with torch.inference_mode():
            for name, net in networks.items():
                parts[f"{name}: pillars + scatter"] = per_frame_ms(
                    lambda b, net=net: net.scatter(net.vfe(b.points, b.point_valid), len(b))
                )
                pseudo = {id(b): net.scatter(net.vfe(b.points, b.point_valid), len(b)) for b in batches}
                parts[f"{name}: backbone + FPN"] = per_frame_ms(lambda b, net=net: net.backbone(pseudo[id(b)]))
                features = {id(b): bev_features(net, b.points, b.point_valid) for b in batches}
                parts[f"{name}: FiLM + head"] = per_frame_ms(
                    lambda b, net=net: decode(net, features[id(b)], b.image_embedding)
                )
            parts["image encode (one fresh image)"] = per_frame_ms(lambda b: full.encode_image(b.image))
        corruption = to_typed(cfg.eval.corruptions, Corruption, "eval.corruptions")
        for name in TEST_TIME_ROWS:
            rng = np.random.default_rng(0)
            parts[f"draw {name}"] = per_frame_ms(
                lambda b, name=name: apply_corruption(name, b.points, b.point_valid, b.image, rng, corruption)
            )
        parts["geometric baseline"] = per_frame_ms(
            lambda b: predict_batch(geometric, b.points.numpy(), b.point_valid.numpy())
        )
        parts["observed masks"] = per_frame_ms(
            lambda b: observed_masks(b.points.numpy(), b.point_valid.numpy(), test.grid)
        )
        rows = (*TRAINED_ROWS, *TEST_TIME_ROWS, *BASELINES)
        metas = {id(b): [test[int(i)].meta for i in b.frame_index] for b in batches}

        def accumulate(b):
            accumulators = RowAccumulators(rows)
            observed = np.ones(b.mask.shape, bool)
            for row in rows:
                accumulators.add(
                    row, b.label.numpy(), b.label.numpy(), b.mask.numpy(), observed, metas[id(b)], "base_route_id"
                )

        parts["accumulate (8 rows)"] = per_frame_ms(accumulate)

        # Before and after alternate batch by batch (the order flipping every time), so a
        # busy spell of a shared machine hits both; wall and process CPU time are both kept.
        timings = {key: {"before": 0.0, "after": 0.0} for key in ("wall_s", "cpu_s")}
        ratios, max_difference = [], 0.0
        order = (("before", straightforward_rows), ("after", predict_rows))
        for repeat in range(rounds + 1):  # the first pass warms up
            for k, batch in enumerate(batches):
                spent, out = {}, {}
                for label, rows_fn in order if (repeat + k) % 2 == 0 else order[::-1]:
                    rng = np.random.default_rng(k)
                    wall, cpu = time.perf_counter(), time.process_time()
                    out[label] = rows_fn(batch, networks, corruption, rng)
                    spent[label] = (time.perf_counter() - wall, time.process_time() - cpu)
                max_difference = max(
                    max_difference, *(float(np.abs(out["after"][r] - out["before"][r]).max()) for r in out["before"])
                )
                if repeat:
                    for label, (wall, cpu) in spent.items():
                        timings["wall_s"][label] += wall
                        timings["cpu_s"][label] += cpu
                    ratios.append(spent["after"][0] / spent["before"][0])
    per_frame = {
        key: {label: round(1000 * t / (n * rounds), 1) for label, t in value.items()} for key, value in timings.items()
    }
    return {
        "frames": n,
        "batch_size": batch_size,
        "threads": torch.get_num_threads(),
        "rounds": rounds,
        "parts_ms_per_frame": {k: round(v, 2) for k, v in parts.items()},
        "network_rows_ms_per_frame": {
            "wall": per_frame["wall_s"],
            "cpu": per_frame["cpu_s"],
            "after_over_before_wall": round(timings["wall_s"]["after"] / timings["wall_s"]["before"], 3),
            "after_over_before_cpu": round(timings["cpu_s"]["after"] / timings["cpu_s"]["before"], 3),
            "after_over_before_median_of_batches": round(float(np.median(ratios)), 3),
            "max_abs_difference": max_difference,
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m marstrav.evaluation.benchmark")
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--out", type=Path, default=None, help="also write the figures here (JSON)")
    args = parser.parse_args()
    result = run(args.frames, args.batch_size, args.rounds, args.threads)
    for name, ms in result["parts_ms_per_frame"].items():
        print(f"{name:40s} {ms:9.1f} ms/frame")
    rows = result["network_rows_ms_per_frame"]
    print(
        f"network rows ({result['frames']} frames, batch {result['batch_size']}, {result['threads']} threads, "
        f"{result['rounds']} rounds): before {rows['wall']['before']:.1f} ms/frame wall "
        f"({rows['cpu']['before']:.1f} CPU), after {rows['wall']['after']:.1f} wall ({rows['cpu']['after']:.1f} "
        f"CPU); after / before: wall {rows['after_over_before_wall']:.3f}, CPU {rows['after_over_before_cpu']:.3f}, "
        f"median over batches {rows['after_over_before_median_of_batches']:.3f}; max |after - before| "
        f"{rows['max_abs_difference']:.1e}"
    )
    if args.out is not None:
        write_json(args.out, result)


if __name__ == "__main__":
    main()
