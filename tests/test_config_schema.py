"""Composition checks the config schema (marstrav.schema): a typo or a wrong type in conf/,
on a command line or in `dvc exp run -S` fails at composition, in one line naming the key."""

import shutil
import subprocess
import sys
import time

import pytest
from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.errors import HydraException
from omegaconf import OmegaConf

from marstrav.config import CONF_DIR, REPO_ROOT, composition_error_line, validated
from marstrav.configs.labels import BGKConfig
from marstrav.errors import ConfigError, InputError
from marstrav.schema import register
from marstrav.testing.config import typed_config

TYPO_EXPERIMENT = "# @package _global_\nlabels:\n  bgk:\n    radus_m: 1.0\n"
BAD_VALUES = [
    ("labels.include_gravity=maybe", "labels.include_gravity", "not a valid bool"),
    ("labels.bgk.radius_m=abc", "labels.bgk.radius_m", "could not be converted to Float"),
    ("+labels.bgk.radus_m=1", "labels.bgk.radus_m", "not in 'BGKConfig'"),
]


def _run(*args, cwd=REPO_ROOT):
    return subprocess.run([*args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_a_misspelt_key_in_a_conf_yaml_file_fails_composition_in_one_line(tmp_path):
    shutil.copytree(CONF_DIR, tmp_path / "conf")
    (tmp_path / "conf" / "experiment" / "typo.yaml").write_text(TYPO_EXPERIMENT)
    register()
    with initialize_config_dir(str(tmp_path / "conf"), version_base=None):
        with pytest.raises(HydraException) as caught:
            hydra_compose(config_name="config", overrides=["experiment=typo"])
    assert (
        composition_error_line(caught.value)
        == "conf/experiment/typo.yaml: labels.bgk.radus_m: Key 'radus_m' not in 'BGKConfig'"
    )


@pytest.mark.parametrize("override, key, cause", BAD_VALUES)
def test_make_params_refuses_a_bad_key_or_value_in_one_line(tmp_path, override, key, cause):
    result = _run(sys.executable, "-m", "marstrav.config", "compose", "--out", str(tmp_path / "p.yaml"), override)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and f"{key}: " in lines[0] and cause in lines[0], lines
    assert not (tmp_path / "p.yaml").exists()


def test_a_stage_command_line_typo_fails_before_the_stage_in_one_line():
    # the acceptance: --cfg job prints the config without running the stage, so
    # without the stage_main check a +key typo would pass
    result = _run(sys.executable, "pipelines/labels.py", "+labels.bgk.radus_m=1", "--cfg", "job")
    assert result.returncode == 2
    assert result.stderr.strip() == "error: conf/: labels.bgk.radus_m: Key 'radus_m' not in 'BGKConfig'"
    assert result.stdout == ""


def test_yaml_booleans_no_and_off_are_false_as_in_yaml_files():
    # OmegaConf reads "no"/"off" as false on a bool field, as YAML 1.1 does in a file (`x: no`
    # is false there): one meaning, never a truthy string. "maybe" is refused (above).
    assert typed_config("labels", "labels.include_gravity=no").include_gravity is False
    assert typed_config("labels", "labels.diff_across_cells=yes").diff_across_cells is True


def test_a_hand_edited_params_yaml_is_checked_at_stage_start():
    params = OmegaConf.load(REPO_ROOT / "params.yaml")
    assert validated(params, "params.yaml").labels.bgk.radius_m == 1.0
    for key, value, cause in [
        ("labels.bgk.radus_m", 1.0, "labels.bgk.radus_m: Key 'radus_m' not in 'BGKConfig'"),
        ("sim.timestep_s", "abc", "sim.timestep_s: Value 'abc' of type 'str' could not be converted to Float"),
        ("labels.bgk.radius_m", -1.0, "labels.bgk.radius_m: must be > 0, got -1.0"),
        ("sim.contact.friction", [1.0, 0.5], "sim.contact.friction: needs 3 values, got 2: [1.0, 0.5]"),
    ]:
        edited = OmegaConf.load(REPO_ROOT / "params.yaml")
        OmegaConf.update(edited, key, value, force_add=True)
        with pytest.raises(InputError) as caught:
            validated(edited, "params.yaml")
        assert str(caught.value) == f"params.yaml: {cause}"
        assert "\n" not in str(caught.value)


def test_range_checks_raise_the_one_config_error_type():
    with pytest.raises(ConfigError, match=r"^labels\.bgk\.radius_m: must be > 0, got 0\.0$"):
        typed_config("labels.bgk", radius_m=0.0)
    assert isinstance(ConfigError("k", "c"), ValueError)
    assert typed_config("labels.bgk") == BGKConfig(radius_m=1.0, resolution_m=0.05, support_threshold=0.5)


def test_gravity_is_written_once_in_conf_sim():
    text = (CONF_DIR / "labels" / "default.yaml").read_text()
    assert 'gravity_world_mps2: [0.0, 0.0, "${marstrav.neg:${sim.gravity_mps2}}"]' in text
    assert "3.72" not in text.replace("-3.72076]", "")  # only the comment's example for real bags
    labels = typed_config("labels", "sim.gravity_mps2=9.81")
    assert labels.gravity_world_mps2 == (0.0, 0.0, -9.81)


def test_dvc_exp_run_set_param_is_refused_before_any_stage(project_copy, tmp_path):
    started = time.perf_counter()
    run = project_copy(tmp_path)
    del run
    for override, key, cause in BAD_VALUES[:1]:
        result = _run("dvc", "exp", "run", "--dry", "-S", override, cwd=tmp_path)
        output = result.stdout + result.stderr
        assert result.returncode != 0, output
        assert "Running stage" not in output and "> python" not in output, output
        first = next(line for line in output.splitlines() if line.startswith("ERROR"))
        assert key in first and cause in first, first
    # a misspelt key written into the copy's conf/ fails DVC's own composition too
    (tmp_path / "conf" / "experiment" / "typo.yaml").write_text(TYPO_EXPERIMENT)
    result = _run("dvc", "exp", "run", "--dry", "-S", "experiment=typo", cwd=tmp_path)
    output = result.stdout + result.stderr
    assert result.returncode != 0 and "labels.bgk.radus_m" in output and "> python" not in output, output
    assert time.perf_counter() - started < 60
