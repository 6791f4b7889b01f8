"""MLflow tracking: one helper every stage uses to open its run, and the tags they share.

The embedded default store is SQLite (`sqlite:///mlflow.db`; the plain `./mlruns`
file store is in maintenance mode in MLflow 3) with artifacts in `mlartifacts/`;
point `tracking.uri` at a server for a team. The `MLFLOW_TRACKING_URI` environment
variable, when set, wins over `tracking.uri` (as in every MLflow tool).

Run names are `stage@item` where a stage runs per item (`terrain@plains`,
`simulate@rocky`, `train@full`), else the stage's name. Every run of one pipeline
invocation carries the same `marstrav.repro_id` tag (`repro_id`).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from marstrav.config import REPO_ROOT

# What a run's results depend on. DVC rewrites files under reports/ and dvc.lock during
# `dvc repro`, so the whole tree would always read dirty.
SOURCE_PATHS = ("src", "conf", "pipelines", "dvc.yaml", "params.yaml", "pyproject.toml")
REPRO_ID_ENV = "MARSTRAV_REPRO_ID"
REPRO_ID_TAG = "marstrav.repro_id"
# The user's MLFLOW_TRACKING_URI, read once, when the process starts its stage:
# mlflow.set_tracking_uri writes the variable itself (for subprocesses to inherit), so
# read later it would name the last store used, not the one the user chose.
_ENV_TRACKING_URI = os.environ.get("MLFLOW_TRACKING_URI")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True).stdout


def git_commit(repo: Path = REPO_ROOT, paths: tuple[str, ...] = SOURCE_PATHS) -> tuple[str, bool]:
    """(commit sha, dirty?) of the checkout, ("unknown", False) outside git.

    Dirty means a changed, staged or untracked (not ignored) file under `paths`;
    changes elsewhere (reports/, dvc.lock) do not count.
    """
    try:
        sha = _git(repo, "rev-parse", "HEAD").strip()
        status = _git(repo, "status", "--porcelain", "--", *paths)
    except (OSError, subprocess.CalledProcessError):
        return "unknown", False
    return sha, bool(status.strip())


def repro_id(repo: Path = REPO_ROOT, paths: tuple[str, ...] = SOURCE_PATHS) -> str:
    """The id that groups the runs of one pipeline invocation (tag `marstrav.repro_id`).

    `$MARSTRAV_REPRO_ID` when set; else 12 hex digits of the sha256 of the commit, the
    uncommitted state of the source paths (`git status` and `git diff HEAD` over them)
    and `$DVC_EXP_NAME` (set by `dvc exp run`). So every stage of one `dvc repro` or
    `dvc exp run` gets the same id, and two invocations share one only when they ran
    the same code and config.
    """
    given = os.environ.get(REPRO_ID_ENV)
    if given:
        return given
    digest = hashlib.sha256()
    try:
        for args in (
            ("rev-parse", "HEAD"),
            ("status", "--porcelain", "--", *paths),
            ("diff", "HEAD", "--binary", "--", *paths),
        ):
            digest.update(_git(repo, *args).encode())
    except (OSError, subprocess.CalledProcessError):
        digest.update(b"no git")
    digest.update(os.environ.get("DVC_EXP_NAME", "").encode())
    return digest.hexdigest()[:12]


def tracking_uri(cfg: DictConfig) -> str:
    """`$MLFLOW_TRACKING_URI` if the process was started with it, else `tracking.uri`."""
    return _ENV_TRACKING_URI or str(cfg.tracking.uri)


def artifact_location(cfg: DictConfig) -> str | None:
    """Where a new experiment keeps its artifacts: `tracking.artifact_root` as a file URI
    for a local store; None (the server's own) for a tracking server."""
    if tracking_uri(cfg).startswith(("http://", "https://", "databricks")):
        return None
    return Path(cfg.tracking.artifact_root).absolute().as_uri()


def stage_run_name(cfg: DictConfig, stage: str, item: str | None = None) -> str:
    """`stage@item` (the item: given, else `only`, the per-item stages' choice), or `stage`."""
    item = item if item is not None else cfg.get("only")
    return f"{stage}@{item}" if item else stage


def run_tags(cfg: DictConfig, stage: str) -> dict[str, str]:
    """The tags every run carries: stage, git commit and dirtiness, experiment, repro id."""
    sha, dirty = git_commit()
    return {
        "marstrav.stage": stage,
        "mlflow.source.git.commit": sha,
        "git_commit": sha,
        "git_dirty": str(dirty),
        "experiment_config": str(cfg.get("experiment_name", "unknown")),
        REPRO_ID_TAG: repro_id(),
    }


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

    db_path = Path(uri[len("sqlite:///") :])
    db_path.parent.mkdir(parents=True, exist_ok=True)
    with open(db_path.with_name(db_path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _experiment_id(cfg: DictConfig) -> str:
    import mlflow

    with _sqlite_store_lock(tracking_uri(cfg)):
        experiment = mlflow.get_experiment_by_name(cfg.tracking.experiment)
        if experiment is not None:
            return experiment.experiment_id
        return mlflow.create_experiment(cfg.tracking.experiment, artifact_location=artifact_location(cfg))


@contextmanager
def stage_run(
    cfg: DictConfig,
    stage: str,
    params: DictConfig | dict | None = None,
    run_name: str | None = None,
    tags: dict[str, str] | None = None,
) -> Iterator[object]:
    """Open an MLflow run named `stage@only` (or `stage`), with `run_tags`.

    `params` (a config subtree) is logged flattened; the whole composed config goes in
    as the `config.yaml` artifact so a run can be reproduced from the UI. The run ends
    FINISHED, FAILED on an error, or KILLED on Ctrl-C or SIGTERM (`config.Interrupted`).
    """
    import mlflow

    mlflow.set_tracking_uri(tracking_uri(cfg))
    all_tags = {**run_tags(cfg, stage), **(tags or {})}
    with mlflow.start_run(
        experiment_id=_experiment_id(cfg), run_name=run_name or stage_run_name(cfg, stage), tags=all_tags
    ) as run:
        try:
            if params is not None:
                mlflow.log_params(flatten(params))
            mlflow.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
            yield run
        except KeyboardInterrupt:
            mlflow.end_run(status="KILLED")
            raise


# ---- `make ui`: where the runs are -----------------------------------------------------

# MLflow 3 opens an experiment in its GenAI view ("Send your first trace"); this query
# opens the classic runs table, where the stages' runs, metrics and models are.
RUNS_VIEW_QUERY = "workflowType=machine_learning"


def runs_url(server_url: str, experiment_id: str | None) -> str:
    """The UI page of an experiment's runs table (the experiments list without an id)."""
    base = server_url.rstrip("/")
    return f"{base}/#/experiments/{experiment_id}/runs?{RUNS_VIEW_QUERY}" if experiment_id else f"{base}/#/experiments"


def experiment_id_in(uri: str, experiment: str) -> str | None:
    """The id of `experiment` in the store at `uri`; None when the store or experiment is
    missing (a SQLite file that does not exist is not created)."""
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///") :]).is_file():
        return None
    import mlflow

    found = mlflow.MlflowClient(tracking_uri=uri).get_experiment_by_name(experiment)
    return None if found is None else found.experiment_id


def main(argv: list[str] | None = None) -> None:
    """`python -m marstrav.tracking ui-url`: print the runs page `make ui` serves."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m marstrav.tracking")
    sub = parser.add_subparsers(dest="command", required=True)
    url = sub.add_parser("ui-url", help="print the URL of the experiment's runs table")
    url.add_argument("--tracking-uri", default=_ENV_TRACKING_URI or "sqlite:///mlflow.db")
    url.add_argument("--server-url", default="http://127.0.0.1:5000")
    url.add_argument("--experiment", default="marstrav")
    args = parser.parse_args(argv)
    experiment_id = experiment_id_in(args.tracking_uri, args.experiment)
    if experiment_id is None:
        print(
            f"no experiment '{args.experiment}' in {args.tracking_uri} yet (run `make repro`); "
            f"experiments: {runs_url(args.server_url, None)}"
        )
    else:
        print(f"runs of '{args.experiment}': {runs_url(args.server_url, experiment_id)}")


if __name__ == "__main__":
    main()
