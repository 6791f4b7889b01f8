"""conf/ is the single source of truth; params.yaml is its composition."""

import ast

import pytest
import yaml
from hydra.utils import instantiate

from marstrav.config import CONF_DIR, REPO_ROOT, compose, compose_params

EXPERIMENTS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))


def test_params_yaml_is_the_composition_of_conf(tmp_path):
    fresh = tmp_path / "params.yaml"
    compose_params(fresh)
    committed = (REPO_ROOT / "params.yaml").read_text()
    assert fresh.read_text() == committed, "params.yaml is stale: run `make params` and commit it"


@pytest.mark.parametrize("overrides", [[], ["experiment=smoke", "seed=3"]])
def test_params_are_written_as_dvc_exp_run_writes_them(tmp_path, overrides):
    # `dvc exp run -S` rewrites params.yaml with DVC's own composition; ours must give the
    # same bytes, or every experiment would show a spurious params diff.
    from dvc.utils.hydra import compose_and_dump

    compose_params(tmp_path / "ours.yaml", overrides)
    compose_and_dump(tmp_path / "theirs.yaml", str(CONF_DIR), None, "config", str(REPO_ROOT), overrides)
    assert (tmp_path / "ours.yaml").read_bytes() == (tmp_path / "theirs.yaml").read_bytes()


def test_three_experiments_exist():
    assert {"smoke", "default", "paper"} <= set(EXPERIMENTS)


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_composes_and_instantiates_its_terrains(experiment):
    cfg = compose([f"experiment={experiment}"])
    assert cfg.experiment_name == experiment
    assert len(cfg.terrains) == 2, "the paper collects in two Mars-like terrains"
    for name, spec in cfg.terrains.items():
        terrain = instantiate(spec, name=name)
        assert terrain.extent_m == cfg.world.extent_m
        assert terrain.resolution_m == cfg.world.resolution_m


def test_the_two_default_terrains_differ_in_statistics():
    cfg = compose([])
    plains, rocky = cfg.terrains.plains, cfg.terrains.rocky
    assert plains.rocks.abundance_k != rocky.rocks.abundance_k
    assert plains.craters.density_per_km2 != rocky.craters.density_per_km2


def test_dvc_params_name_keys_that_exist():
    dvc = yaml.safe_load((REPO_ROOT / "dvc.yaml").read_text())
    params = yaml.safe_load((REPO_ROOT / "params.yaml").read_text())
    for stage in dvc["stages"].values():
        body = stage.get("do", stage)
        for key in body.get("params", []):
            head = key.split(".")[0]
            assert head in params, f"dvc.yaml names param {key!r} that params.yaml lacks"


def test_stage_scripts_load_config_only_through_stage_main():
    for script in (REPO_ROOT / "pipelines").glob("*.py"):
        source = script.read_text()
        tree = ast.parse(source)
        imported = {
            alias.name
            for node in ast.walk(tree)
            if isinstance(node, (ast.Import, ast.ImportFrom))
            for alias in node.names
        }
        assert "stage_main" in imported, f"{script.name} must use marstrav.config.stage_main"
        assert "argparse" not in imported and "sys.argv" not in source, script.name
        assert "params.yaml" not in source, f"{script.name} reads params.yaml by hand"
