"""DVC stage `dataset`: bags + poses + TC maps -> sharded training frames, reports/metrics/dataset.json.

python pipelines/dataset.py                              # every terrain's OK bags
python pipelines/dataset.py dataset.lidar_stride=5 dataset.image_hw=null
"""

import mlflow
from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.data.build import run_dataset_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "dataset", params=cfg.dataset):
        summary = run_dataset_stage(cfg)
        mlflow.log_metrics(
            {
                **{f"frames.{split}": n for split, n in summary["frames"].items()},
                "coloured_point_fraction": summary["coloured_point_fraction"],
                "labelled_cell_fraction": summary["labelled_cell_fraction"],
                "points_per_frame_mean": summary["points_per_frame"]["mean"],
                "duration_s": summary["duration_s"],
            }
        )


if __name__ == "__main__":
    main()
