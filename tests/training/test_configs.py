"""The training config groups compose, instantiate, and agree with the lines for config.yaml."""

import shutil
from pathlib import Path

import pytest
import torch
from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.utils import instantiate
from lightning.pytorch.strategies import DDPStrategy
from omegaconf import OmegaConf

from marstrav.config import CONF_DIR, compose
from marstrav.models.variants import variant_config
from marstrav.training.stage import run_paths, variant_model_config

# The lines proposed for conf/config.yaml's defaults list (before `_self_`).
CONFIG_YAML_LINES = [
    "  - model: default",
    "  - variants: default",
    "  - train: default",
    "  - trainer: cpu",
    "  - datamodule: default",
]


@pytest.fixture(scope="module")
def added():
    # Composing without these needs "+group=option"; with them in config.yaml, nothing.
    text = (CONF_DIR / "config.yaml").read_text()
    return [f"+{line.strip()[2:].replace(': ', '=')}" for line in CONFIG_YAML_LINES if line.strip() not in text]


def test_train_groups_hold_the_paper_optimizer_and_cpu_defaults(added):
    cfg = compose(added)
    assert cfg.variant == "full" and cfg.train.seed == cfg.seed
    optimizer = instantiate(cfg.train.optimizer)(params=[torch.nn.Parameter(torch.zeros(1))])
    # the default experiment's peak lr, 1.5e-4 for its short budget; conf/train holds the paper's 1e-4
    assert isinstance(optimizer, torch.optim.Adam) and optimizer.defaults["lr"] == 1.5e-4
    assert compose([*added, "experiment=paper"]).train.optimizer.lr == 1e-4
    assert cfg.datamodule.batch_size == cfg.train.batch_size == 4
    assert run_paths(cfg).checkpoints == Path("data/models/full/checkpoints")
    assert cfg.datamodule.augment == cfg.train.augment
    trainer = instantiate(cfg.trainer, logger=False, enable_checkpointing=False)
    assert trainer.accelerator.__class__.__name__ == "CPUAccelerator"
    assert torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(False)  # Trainer() switched torch's global flag on


def test_variant_selects_its_network_config(added):
    for variant, color, encoder in (("full", True, True), ("no_color", False, True), ("no_image_encoder", True, False)):
        model = variant_model_config(compose([*added, f"variant={variant}"]))
        assert (model.use_color, model.use_image_encoder) == (color, encoder)
    cfg = compose([*added, "variant=no_color"])
    paths = run_paths(cfg)
    assert paths.output == Path("data/models/no_color")
    assert paths.metrics_file == Path("reports/metrics/train_no_color.json")
    assert paths.figure_file == Path("reports/figures/train_costmaps_no_color.png")


def test_ddp_and_gpu_trainer_configs(added):
    trainer_added = [o for o in added if not o.startswith("+trainer=")]
    plus = "+" if "+trainer=cpu" in added else ""
    ddp = compose([*trainer_added, f"{plus}trainer=ddp"]).trainer
    assert isinstance(instantiate(ddp.strategy), DDPStrategy)
    gpu = compose([*trainer_added, f"{plus}trainer=gpu"]).trainer
    assert gpu.accelerator == "gpu" and gpu.precision == "bf16-mixed"


@pytest.mark.parametrize("experiment", ["smoke", "default", "paper"])
def test_every_experiment_composes_with_the_training_groups(added, experiment):
    cfg = compose([*added, f"experiment={experiment}"])
    assert list(cfg.variants) == ["full", "no_color", "no_image_encoder"]
    assert variant_config(cfg, "full").grid.cell_size_m == cfg.bev.cell_size_m


def test_proposed_config_yaml_lines_give_the_same_composition(added, tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    text = (conf / "config.yaml").read_text()
    missing = [line for line in CONFIG_YAML_LINES if line.strip() not in text]
    (conf / "config.yaml").write_text(text.replace("  - _self_\n", "\n".join(missing + ["  - _self_\n"]), 1))
    with initialize_config_dir(str(conf), version_base="1.3"):
        listed = hydra_compose(config_name="config")
    OmegaConf.resolve(listed)
    assert OmegaConf.to_container(listed) == OmegaConf.to_container(compose(added))  # key order aside


def test_each_experiment_names_its_image_encoder(added):
    default, paper, smoke = (compose([*added, f"experiment={e}"]) for e in ("default", "paper", "smoke"))
    assert default.image_encoder.name == "dinov2_s14_pkg" and default.image_encoder.image_size_px == 112
    assert default.image_encoder.onnx_sha256 == "198644e37de36674974f453a9aebfc0120b168b9414cce18d4dceb576fbdf355"
    assert (paper.image_encoder.name, paper.image_encoder.image_size_px) == ("dinov3_local", 224)
    assert paper.image_encoder.weights_path == "data/weights/dinov3-vits16"
    assert (smoke.image_encoder.name, smoke.image_encoder.hidden_size) == ("random", 64)
    for cfg in (default, paper, smoke):  # one encoder, shared; none for No-Image-Encoder
        full, no_color, no_image_encoder = (variant_config(cfg, v) for v in cfg.variants)
        assert full.image_encoder == no_color.image_encoder == cfg.image_encoder
        assert no_image_encoder.image_encoder is None


def test_a_multirun_job_writes_under_its_own_job_folder(added, tmp_path):
    """`python pipelines/train.py -m ...`: each job's checkpoints, metrics and figure go to
    <sweep dir>/<job>/, not data/models and reports/ (jobs would overwrite each other)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    cfg = compose([*added, "variant=no_color"])
    job = tmp_path / "multirun" / "2026-12-21_00-00-00" / "3"
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        with_hydra = hydra_compose(config_name="config", overrides=added, return_hydra_config=True)
    with_hydra.hydra.mode, with_hydra.hydra.runtime.output_dir = RunMode.MULTIRUN, str(job)
    HydraConfig.instance().set_config(with_hydra)  # as Hydra's launcher does in each job
    try:
        paths = run_paths(cfg)
    finally:
        HydraConfig.instance().cfg = None
    assert paths.checkpoints == job / "models" / "no_color" / "checkpoints"
    assert paths.run_state == job / "models" / "no_color" / "checkpoints" / "run.json"
    assert paths.metrics_file == job / "metrics" / "train_no_color.json"
    assert paths.figure_file == job / "figures" / "train_costmaps_no_color.png"
    assert run_paths(cfg).checkpoints == Path("data/models/no_color/checkpoints")  # a single run: conf/paths
