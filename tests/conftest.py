"""Shared fixtures: tests run headless, offline, on small configs."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# Tests name their own MLflow stores (tracking.uri); a MLFLOW_TRACKING_URI from the shell
# would win over them (marstrav.tracking.tracking_uri).
os.environ.pop("MLFLOW_TRACKING_URI", None)
os.environ.pop("MARSTRAV_REPRO_ID", None)

import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

PROJECT_FILES = ["conf", "pipelines", "src", "dvc.yaml", ".dvc/config", ".dvcignore"]


def _project_copy(root: Path, timeout_s: float = 600):
    """The project's code and DVC files copied to `root` as a git repo with smoke params;
    returns run(*args) -> output, which runs a command there and asserts it succeeds."""
    from marstrav.config import REPO_ROOT

    for name in PROJECT_FILES:
        source, target = REPO_ROOT / name, root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(source, target)
    (root / ".gitignore").write_text("/data/\nmlflow.db*\nmlartifacts/\n")
    env = dict(
        os.environ,
        PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        GIT_AUTHOR_NAME="t",
        GIT_AUTHOR_EMAIL="t@t",
        GIT_COMMITTER_NAME="t",
        GIT_COMMITTER_EMAIL="t@t",
    )
    env.pop("MLFLOW_TRACKING_URI", None)  # the copy's stages use its own store (tracking.uri)

    def run(*args):
        result = subprocess.run(list(args), cwd=root, env=env, capture_output=True, text=True, timeout=timeout_s)
        assert result.returncode == 0, f"{args}: {result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        return result.stdout + result.stderr

    run(sys.executable, "-m", "marstrav.config", "compose", "--out", "params.yaml", "experiment=smoke")
    run("git", "init", "-q")
    run("git", "add", "-A")
    run("git", "commit", "-qm", "init")
    return run


@pytest.fixture(autouse=True)
def _no_leaked_tracking_uri():
    """mlflow.set_tracking_uri writes MLFLOW_TRACKING_URI into os.environ: a stage that a
    later test starts as a subprocess would take that store for the user's choice."""
    os.environ.pop("MLFLOW_TRACKING_URI", None)
    yield
    os.environ.pop("MLFLOW_TRACKING_URI", None)


@pytest.fixture(scope="session")
def project_copy():
    """Factory: project_copy(root, timeout_s=600) -> run (see _project_copy)."""
    return _project_copy
