"""MLflow tracking: one helper every stage uses to open its run.

The embedded default store is SQLite (`sqlite:///mlflow.db`; the plain `./mlruns`
file store is in maintenance mode in MLflow 3) with artifacts in `mlartifacts/`;
point `tracking.uri` at a server for a team.
"""

from __future__ import annotations

import subprocess
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from omegaconf import DictConfig, OmegaConf

from marstrav.config import REPO_ROOT


def git_commit(repo: Path = REPO_ROOT) -> tuple[str, bool]:
    """(commit sha, dirty?) of the checkout, ("unknown", False) outside git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                             text=True, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=repo, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown", False
    return sha, bool(status.strip())


def flatten(node: object, prefix: str = "") -> dict[str, str]:
    """Flatten a config into dotted keys, values as strings (MLflow params)."""
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    out: dict[str, str] = {}
    if isinstance(node, dict):
        for key, value in node.items():
            out.update(flatten(value, f"{prefix}{key}."))
    else:
        out[prefix.rstrip(".")] = str(node)
    return out


@contextmanager
def _sqlite_store_lock(uri: str) -> Iterator[None]:
    """Serialise first use of a SQLite store: parallel shards would race its migration."""
    if not uri.startswith("sqlite:///"):
        yield
        return
    import fcntl

    db_path = Path(uri[len("sqlite:///"):])
    db_path.parent.mkdir(parents=True, exist_ok=True)
    with open(db_path.with_name(db_path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _experiment_id(tracking: DictConfig) -> str:
    import mlflow

    with _sqlite_store_lock(str(tracking.uri)):
        return _get_or_create_experiment(mlflow, tracking)


def _get_or_create_experiment(mlflow, tracking: DictConfig) -> str:
    experiment = mlflow.get_experiment_by_name(tracking.experiment)
    if experiment is not None:
        return experiment.experiment_id
    artifact_root = Path(tracking.artifact_root)
    if not artifact_root.is_absolute():
        artifact_root = Path.cwd() / artifact_root
    return mlflow.create_experiment(tracking.experiment, artifact_location=artifact_root.as_uri())


@contextmanager
def stage_run(cfg: DictConfig, stage: str, params: DictConfig | dict | None = None,
              run_name: str | None = None, tags: dict[str, str] | None = None) -> Iterator[object]:
    """Open an MLflow run tagged with the git commit and the stage name.

    `params` (a config subtree) is logged flattened; the whole composed config goes in
    as the `config.yaml` artifact so a run can be reproduced from the UI. The run ends
    FINISHED, FAILED on an error, or KILLED on Ctrl-C or SIGTERM (`config.Interrupted`).
    """
    import mlflow

    mlflow.set_tracking_uri(cfg.tracking.uri)
    sha, dirty = git_commit()
    all_tags = {"marstrav.stage": stage, "mlflow.source.git.commit": sha,
                "git_commit": sha, "git_dirty": str(dirty),
                "experiment_config": str(cfg.get("experiment_name", "unknown"))}
    all_tags.update(tags or {})
    with mlflow.start_run(experiment_id=_experiment_id(cfg.tracking),
                          run_name=run_name or stage, tags=all_tags) as run:
        try:
            if params is not None:
                mlflow.log_params(flatten(params))
            mlflow.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
            yield run
        except KeyboardInterrupt:
            mlflow.end_run(status="KILLED")
            raise
