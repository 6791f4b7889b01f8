"""DVC stage `navigate`: closed-loop drives per start-goal pair and costmap source -> reports/navigation.md."""

import os

# Before torch loads OpenMP: idle threads sleep instead of spinning (see pipelines/evaluate.py).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import mlflow  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from marstrav.config import stage_main  # noqa: E402
from marstrav.layout import Layout  # noqa: E402
from marstrav.navigate.stage import run_navigate_stage  # noqa: E402
from marstrav.tracking import stage_run  # noqa: E402


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "navigate", params=cfg.navigate):
        summary = run_navigate_stage(cfg)
        mlflow.log_metrics({f"{source}.successes": n for source, n in summary["success"].items()})
        layout = Layout.from_paths(cfg.paths)
        for path in (layout.reports / "navigation.md", layout.reports / "navigation.csv"):
            mlflow.log_artifact(str(path))


if __name__ == "__main__":
    main()
