"""Acceptance: the DVC pipeline reproduces, skips when nothing changed, and a changed
terrain parameter in conf/ re-runs only what depends on it."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from marstrav.config import REPO_ROOT

COPIED = ["conf", "pipelines", "src", "dvc.yaml", ".dvc/config", ".dvcignore"]


def _run(args, cwd):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
               GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{args}: {result.stdout}\n{result.stderr}"
    return result.stdout + result.stderr


@pytest.fixture
def project(tmp_path):
    for name in COPIED:
        source = REPO_ROOT / name
        target = tmp_path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(source, target)
    (tmp_path / ".gitignore").write_text("/data/\nmlflow.db\nmlartifacts/\n")
    _run([sys.executable, "-m", "marstrav.config", "compose", "--out", "params.yaml", "experiment=smoke"], tmp_path)
    _run(["git", "init", "-q"], tmp_path)
    _run(["git", "add", "-A"], tmp_path)
    _run(["git", "commit", "-qm", "init"], tmp_path)
    return tmp_path


def test_repro_then_noop_then_only_the_changed_terrain(project):
    # the terrain stages only: the whole pipeline runs in the slow end-to-end test
    first = _run(["dvc", "repro", "terrain_report"], project)
    assert "Running stage 'terrain@plains'" in first and "Running stage 'terrain@rocky'" in first
    assert (project / "reports/terrain.json").is_file()
    assert (project / "reports/figures/terrain_rocky.png").is_file()

    again = _run(["dvc", "repro", "terrain_report"], project)
    assert "Running stage" not in again

    rocky = project / "conf/terrain/rocky.yaml"
    rocky.write_text(rocky.read_text().replace("rms_slope_deg: 3.5", "rms_slope_deg: 3.8"))
    changed = _run(["dvc", "exp", "run", "terrain_report", "-S", "experiment=smoke"], project)
    assert "Running stage 'terrain@rocky'" in changed
    assert "Running stage 'terrain@plains'" not in changed
    assert "rms_slope_deg: 3.8" in (project / "params.yaml").read_text()
