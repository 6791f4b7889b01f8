"""marstrav.layout: every output path, from the roots of conf/paths (worked values)."""

import dataclasses
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from marstrav.config import REPO_ROOT, compose
from marstrav.errors import InputError
from marstrav.layout import Layout
from marstrav.selection import selected_terrain_names


@pytest.fixture(scope="module")
def default_cfg():
    return compose([])


def test_the_default_roots_give_the_paths_the_stages_have_always_written(default_cfg):
    layout = Layout.from_paths(default_cfg.paths)
    expected = {
        layout.terrain_meta("rocky"): "data/terrain/rocky/meta.json",
        layout.routes_plan("rocky"): "data/bags/rocky/routes.json",
        layout.segment_result("rocky", "rocky-seg0001"): "data/bags/rocky/results/rocky-seg0001.json",
        layout.manifest("rocky"): "data/bags/rocky/manifest.json",
        layout.bag("rocky", "rocky-seg0001"): "data/bags/rocky/rocky-seg0001",
        layout.odometry_poses("rocky", "kiss_icp", "rocky-seg0001"): "data/odometry/rocky/kiss_icp/rocky-seg0001.tum",
        layout.odometry_poses("plains", "ground_truth", "p-2"): "data/odometry/plains/ground_truth/p-2.tum",
        layout.kiss_icp_bag("rocky", "rocky-seg0001"): "data/odometry/rocky/kiss_icp/rocky-seg0001",
        layout.tc_normalizer: "data/labels/tc_normalizer.json",
        layout.label_cells("rocky", "rocky-seg0001"): "data/labels/rocky/rocky-seg0001/cells.csv",
        layout.tc_map("rocky", "rocky-seg0001"): "data/labels/rocky/rocky-seg0001/tc_map.npz",
        layout.encoder_description: "data/encoders/encoder.json",
        layout.best_checkpoint("no_color"): "data/models/no_color/checkpoints/best.ckpt",
        layout.run_state("full"): "data/models/full/checkpoints/run.json",
        layout.last_checkpoint("full"): "data/models/full/checkpoints/last.ckpt",
        layout.curves("full"): "data/models/full/curves.json",
        layout.curves("full", "csv"): "data/models/full/curves.csv",
        layout.curves_plot("full"): "reports/metrics/curves_full.csv",
        layout.eval_predictions: "data/eval/predictions",
        layout.metrics("simulate_rocky"): "reports/metrics/simulate_rocky.json",
        layout.report("odometry"): "reports/odometry.json",
        layout.figure("odometry"): "reports/figures/odometry.png",
        layout.ablation_table("md"): "reports/ablation.md",
        layout.benchmark("train.json"): "reports/benchmarks/train.json",
    }
    assert {str(path): want for path, want in expected.items()} == {want: want for want in expected.values()}


def test_each_root_moves_only_its_own_paths(tmp_path, default_cfg):
    paths = OmegaConf.to_container(default_cfg.paths)
    layout = Layout.from_paths({**paths, "labels": str(tmp_path / "labels")})
    assert layout.tc_normalizer == tmp_path / "labels" / "tc_normalizer.json"
    assert layout.tc_map("t", "r") == tmp_path / "labels" / "t" / "r" / "tc_map.npz"
    assert layout.manifest("t") == Path("data/bags/t/manifest.json")
    # a staging folder: the same names under another root (the odometry stage)
    staged = dataclasses.replace(layout, odometry=tmp_path / ".odometry.partial")
    assert staged.odometry_poses("t", "kiss_icp", "r") == tmp_path / ".odometry.partial" / "t" / "kiss_icp" / "r.tum"


def test_the_config_keys_that_repeat_a_layout_path_agree_with_it(default_cfg):
    # Until these keys go from conf/, they must name what the layout names.
    layout = Layout.from_paths(default_cfg.paths)
    assert Path(default_cfg.dataset.out_dir) == layout.dataset
    assert Path(default_cfg.dataset.metrics_path) == layout.metrics("dataset")
    assert Path(default_cfg.datamodule.dataset_dir) == layout.dataset
    assert not {"models_dir", "metrics_dir", "figures_dir"} & set(default_cfg.train)  # training writes via the layout


def test_the_layouts_stage_outputs_are_declared_in_dvc_yaml(default_cfg):
    layout = Layout.from_paths(default_cfg.paths)
    text = (REPO_ROOT / "dvc.yaml").read_text()
    for key, root in OmegaConf.to_container(default_cfg.paths).items():
        text = text.replace(f"${{paths.{key}}}", root)
    declared = set()
    for body in yaml.safe_load(text)["stages"].values():
        keys = body.get("foreach", [None])
        if isinstance(keys, str):  # foreach over a config dict: its keys
            keys = list(default_cfg[keys.strip("${}")])
        stage = body.get("do", body)
        for key in keys:
            for out in stage.get("outs", []) + stage.get("metrics", []) + stage.get("plots", []):
                name = next(iter(out)) if isinstance(out, dict) else out
                declared.add(name.replace("${key}", str(key)).replace("${item}", str(key)))
    named = [layout.metrics(f"terrain_{t}") for t in default_cfg.terrains]
    named += [layout.metrics(f"simulate_{t}") for t in default_cfg.terrains]
    named += [layout.figure(f"{kind}_{t}") for t in default_cfg.terrains for kind in ("terrain", "routes", "sim")]
    named += [layout.metrics(s) for s in ("odometry", "labels", "dataset", "label_quality", "ablation", "evaluate")]
    named += [layout.report(s) for s in ("terrain", "odometry", "labels", "label_quality")]
    named += [
        layout.figure("label_quality"),
        layout.figure("odometry"),
        layout.odometry,
        layout.labels,
        layout.dataset,
        layout.encoders,
    ]
    named += [layout.model_dir(v) for v in default_cfg.variants]
    named += [layout.curves_plot(v) for v in default_cfg.variants]
    named += [layout.metrics(f"train_{v}") for v in default_cfg.variants]
    named += [
        layout.ablation_table("md"),
        layout.ablation_table("csv"),
        layout.report("summary"),
        layout.eval_predictions.parent,
        layout.terrain_dir(next(iter(default_cfg.terrains))),
    ]
    assert sorted(str(p) for p in named if str(p) not in declared) == []


def test_only_selects_one_terrain_and_a_typo_is_one_line():
    cfg = OmegaConf.create({"terrains": {"plains": {}, "rocky": {}}, "only": None})
    assert selected_terrain_names(cfg) == ["plains", "rocky"]
    cfg.only = "rocky"
    assert selected_terrain_names(cfg) == ["rocky"]
    cfg.only = "rokcy"
    with pytest.raises(InputError, match=r"^only=rokcy: no such terrain \(have plains, rocky\)$"):
        selected_terrain_names(cfg)
    assert selected_terrain_names(OmegaConf.create({"terrains": {"a": {}}})) == ["a"]  # no `only` key at all
