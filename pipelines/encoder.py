"""DVC stage `encoder`: the frozen image encoder of conf/image_encoder, built once ->
data/encoders/ (the packaged DINOv2's converted weights, encoder.json)."""

from omegaconf import DictConfig

from marstrav.config import stage_main
from marstrav.models.encoder_stage import run_encoder_stage
from marstrav.tracking import stage_run


@stage_main
def main(cfg: DictConfig) -> None:
    with stage_run(cfg, "encoder", params=cfg.image_encoder):
        run_encoder_stage(cfg)


if __name__ == "__main__":
    main()
