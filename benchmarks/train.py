"""Costmap network speed on this CPU: training samples/s, batch-1 latency, ONNX Runtime.

    .venv/bin/python benchmarks/train.py [--steps 3] [--runs 5] [--threads 2]

Writes reports/benchmarks/train.json. Two configs: `default` (the CPU default:
ResNet-18, batch 4) and `paper` (ResNet-50, batch 8), both the full variant with the
default image encoder (the packaged DINOv2 ViT-S/14 at 112 px) on the default 100 x 100
BEV grid, fed synthetic frames of 20,000 points (a MID-360 at 10 Hz) and 240 x 320 images.
`image_encoders` times each encoder choice alone, per image, at the sizes that matter
for the 45-minute budget (112 px, the CPU default; 224 px, the ViTs' own size).

Training is timed twice: with cached image embeddings (clean images) and with every
image encoded afresh (augmented images). The ONNX graph is the network after point
grouping, as PointPillars deployments run it: pillar point features, pillar indices
and the image embedding in, costmap out; grouping stays in PyTorch and is timed apart.
Each figure is the best of --runs (or --steps) timed repeats after one warm-up, as in
benchmarks/labels.py: on a shared machine the fastest repeat is the least disturbed.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from torch.nn import functional as F

from marstrav.config import compose
from marstrav.data.datamodule import CostmapDataModule
from marstrav.io.files import write_json
from marstrav.layout import Layout
from marstrav.models.pillars import Pillars
from marstrav.models.variants import variant_config
from marstrav.testing.dataset import make_synthetic_dataset
from marstrav.training.module import CostmapModule

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"default": [], "paper": ["model.backbone_depth=50", "train.batch_size=8"]}
# Until conf/config.yaml lists the training groups itself.
TRAINING_GROUPS = ["+train=default", "+trainer=cpu", "+datamodule=default", "+model=default", "+variants=default"]
POINTS_PER_FRAME = 20_000
IMAGE_HW = (240, 320)


def training_config(overrides: list[str]):
    listed = "train" in compose([])
    return compose(overrides if listed else [*TRAINING_GROUPS, *overrides])


def best_s(fn, repeats: int) -> float:
    fn()  # warm-up: oneDNN primitives, allocator
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def batch_of(dataset: Path, cfg, batch_size: int):
    datamodule = CostmapDataModule(dataset, batch_size=batch_size, seed=0, augment=cfg.train.augment)
    datamodule.setup()
    return next(iter(datamodule.train_dataloader()))


def train_step(module: CostmapModule, optimizer, batch):
    def step():
        loss = module.loss(module(batch), batch.label, batch.mask).total
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return step


def bench_training(module: CostmapModule, cfg, batch, steps: int) -> dict:
    module.train()
    optimizer = instantiate(cfg.train.optimizer)(params=[p for p in module.parameters() if p.requires_grad])
    with torch.no_grad():
        cached = module.network.encode_image(batch.image)
    out = {"batch_size": len(batch)}
    for name, embedding in (("cached_embeddings", cached), ("encoding_images", None)):
        batch.image_embedding = embedding
        batch.embedding_valid = None if embedding is None else torch.ones(len(batch), dtype=torch.bool)
        seconds = best_s(train_step(module, optimizer, batch), steps)
        out[name] = {"step_s": seconds, "samples_per_s": len(batch) / seconds}
    return out


class PillarsToCostmap(torch.nn.Module):
    """CostmapNet after grouping: pillar PointNet, scatter, backbone, FiLM, head.

    The scatter-max starts from zeros with the zeros included: exact, because the
    PointNet output is post-ReLU (>= 0) and every pillar holds a point.
    """

    def __init__(self, network) -> None:
        super().__init__()
        self.network = network

    def forward(self, point_features, pillar_of_point, flat_cell_index, image_embedding):
        vfe = self.network.vfe
        per_point = F.relu(vfe.norm(vfe.linear(point_features)))
        index = pillar_of_point.unsqueeze(1).expand(-1, vfe.out_channels)
        pillars = per_point.new_zeros(flat_cell_index.shape[0], vfe.out_channels)
        pillars = pillars.scatter_reduce(0, index, per_point, "amax", include_self=True)
        pseudo_image = self.network.scatter(Pillars(pillars, flat_cell_index), 1)
        return self.network.head(self.network.film(self.network.backbone(pseudo_image), image_embedding))


def bench_inference(network, batch, runs: int, onnx_dir: Path) -> dict:
    network.eval()
    points, valid, image = batch.points[:1], batch.point_valid[:1], batch.image[:1]
    with torch.no_grad():
        embedding = network.encode_image(image)
        reference = network(points, valid, image_embedding=embedding)
        grouped = network.vfe.point_features(points, valid)
        out = {
            "points": int(valid.sum()),
            "torch_image_ms": 1e3 * best_s(lambda: network(points, valid, image=image), runs),
            "torch_embedding_ms": 1e3 * best_s(lambda: network(points, valid, image_embedding=embedding), runs),
            "torch_grouping_ms": 1e3 * best_s(lambda: network.vfe.point_features(points, valid), runs),
            "torch_encoder_ms": 1e3 * best_s(lambda: network.encode_image(image), runs),
        }
    out["onnx"] = bench_onnx(network, grouped, embedding, reference, runs, onnx_dir)
    return out


def bench_onnx(network, grouped, embedding, reference, runs: int, folder: Path) -> dict:
    import onnxruntime

    path = folder / "costmap_net.onnx"
    inputs = (grouped.features, grouped.pillar_of_point, grouped.flat_cell_index, embedding)
    names = ["point_features", "pillar_of_point", "flat_cell_index", "image_embedding"]
    start = time.perf_counter()
    with torch.no_grad():
        torch.onnx.export(
            PillarsToCostmap(network).eval(),
            inputs,
            str(path),
            input_names=names,
            output_names=["costmap"],
            opset_version=18,
            dynamo=False,
            dynamic_axes={
                "point_features": {0: "points"},
                "pillar_of_point": {0: "points"},
                "flat_cell_index": {0: "pillars"},
            },
        )
    export_s = time.perf_counter() - start
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = torch.get_num_threads()
    options.log_severity_level = 3  # dynamic pillar counts make ORT warn about shape merges
    session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    feeds = {name: tensor.numpy() for name, tensor in zip(names, inputs)}
    costmap = session.run(None, feeds)[0]
    return {
        "opset": 18,
        "export_s": export_s,
        "file_mb": path.stat().st_size / 2**20,
        "max_abs_diff_vs_torch": float(np.abs(costmap - reference.numpy()).max()),
        "onnxruntime_ms": 1e3 * best_s(lambda: session.run(None, feeds), runs),
        "onnxruntime_version": onnxruntime.__version__,
    }


ENCODER_CHOICES = {
    "dinov2_s14_pkg_112px": ["image_encoder=dinov2_s14_pkg"],
    "dinov2_s14_pkg_224px": ["image_encoder=dinov2_s14_pkg", "image_encoder.image_size_px=224"],
    "random_dinov3_s16_112px": ["image_encoder=random"],
}


def bench_encoders(runs: int, cache_dir: Path) -> dict:
    """ms per image of each frozen encoder, batch 1 and batch 4 (the training batch)."""
    from omegaconf import OmegaConf

    from marstrav.models.costmap_net import build_image_encoder

    out = {}
    for name, overrides in ENCODER_CHOICES.items():
        cfg = training_config([*overrides, f"paths.encoders={cache_dir}"])
        encoder = build_image_encoder(OmegaConf.to_container(cfg.image_encoder, resolve=True))
        with torch.no_grad():
            images = torch.rand(4, 3, *IMAGE_HW, generator=torch.Generator().manual_seed(0))
            out[name] = {
                "image_size_px": encoder.image_size_px,
                "pretrained": encoder.pretrained,
                "batch1_ms_per_image": 1e3 * best_s(lambda: encoder(images[:1]), runs),
                "batch4_ms_per_image": 1e3 * best_s(lambda: encoder(images), runs) / 4,
            }
        print(name, out[name], flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3, help="timed training steps per mode")
    parser.add_argument("--runs", type=int, default=5, help="timed inference runs")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    report = {
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "torch_threads": args.threads,
            "load_average_1m": os.getloadavg()[0],
            "torch": torch.__version__,
            "device": "cpu",
        },
        "inputs": {"points_per_frame": POINTS_PER_FRAME, "image_hw": list(IMAGE_HW)},
        "configs": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, overrides in CONFIGS.items():
            cfg = training_config([*overrides, f"paths.encoders={tmp}/encoders"])
            dataset = tmp / "dataset"
            if not dataset.exists():
                report["inputs"]["bev_shape"] = [
                    round((cfg.bev.x_max_m - cfg.bev.x_min_m) / cfg.bev.cell_size_m),
                    round((cfg.bev.y_max_m - cfg.bev.y_min_m) / cfg.bev.cell_size_m),
                ]
                grid = {k: cfg.bev[k] for k in ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "cell_size_m")}
                make_synthetic_dataset(
                    dataset, n_frames=16, grid=grid, image_hw=IMAGE_HW, points_per_frame=POINTS_PER_FRAME
                )
            torch.manual_seed(0)
            network = instantiate(variant_config(cfg, "full"))
            module = CostmapModule(network, instantiate(cfg.loss), instantiate(cfg.train.optimizer))
            batch = batch_of(dataset, cfg, cfg.train.batch_size)
            entry = {
                "backbone_depth": cfg.model.backbone_depth,
                "parameters_m": sum(p.numel() for p in network.parameters()) / 1e6,
                "trainable_parameters_m": sum(p.numel() for p in network.parameters() if p.requires_grad) / 1e6,
                "train": bench_training(module, cfg, batch, args.steps),
            }
            folder = tmp / name
            folder.mkdir()
            entry["inference_batch1"] = bench_inference(network, batch, args.runs, folder)
            report["configs"][name] = entry
            print(name, entry, flush=True)
        report["image_encoders"] = bench_encoders(args.runs, tmp / "encoders")
    report["machine"]["load_average_1m_end"] = os.getloadavg()[0]
    out = ROOT / Layout.from_paths(training_config([]).paths).benchmark("train.json")
    write_json(out, report)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
