"""`marstrav ...`: one-off commands on a user's own files (not pipeline stages).

    marstrav label BAG --out DIR [--imu-topic T] [--lidar-topic T] [--odom-topic T]
                   [--poses kiss_icp|odom] [--normalizer PATH] [--config-override KEY=VALUE ...]
    marstrav predict BAG --model CKPT|MODEL_URI --out OUT [--variant NAME] [--every N] [--max-frames N]
                   [--only-observed] [topic and --poses options as label] [-- KEY=VALUE ...]

Parameters come from the project config (`conf/`, composed by `marstrav.config.compose`),
so labels made here follow conf/labels exactly as the pipeline does; options and
``--config-override`` change it for this run only. Bad input ends with exit code 2 and
one line ``error: <file>: <cause>``; outputs are written only when everything worked,
each under a temporary name first.

`label` choices where a user's bag leaves room:

- tc (normalised): with ``--normalizer PATH``; else the training-route normaliser the
  labels stage stores (`marstrav.layout.Layout.tc_normalizer`:
  ``<paths.labels>/tc_normalizer.json``, relative to the repository), so a user's
  cells share the training scale; else, with a warning, one fitted on this bag's own
  cells (then tc only ranks the cells of this bag).
- ``--poses odom`` takes the odometry topic's child frame as the base frame and its
  frame as the odometry frame of the cell centres; ``--poses kiss_icp`` (the pipeline's
  default) runs `marstrav.odometry.trajectory_for_labels` with conf/odometry.

`predict` (`marstrav.predict`) builds each frame's network input with the dataset stage's
own code (conf/dataset, conf/bev) and the network from `model` with `variants.<variant>` of the
composed config, so the config must be the one the checkpoint was trained with: Hydra
overrides go after ``--`` (or in ``--config-override``), e.g. ``-- experiment=smoke``.
An MLflow model (``--model models:/marstrav-costmap@full``) brings its network config
along; the frames still follow the composed conf/dataset and conf/bev.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from marstrav.errors import InputError

EXIT_INPUT_ERROR = 2


# ---- shared steps ------------------------------------------------------------------


def _compose(overrides: list[str]):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from marstrav.config import CONF_DIR, compose, composition_error_line

    # blame the overrides only when there are some
    source = "--config-override" if overrides else CONF_DIR
    try:
        return compose(overrides)
    except InputError as err:  # a value out of range (the config dataclasses' checks)
        raise InputError(source, err.cause) from None
    except HydraException as err:  # a misspelt key, a wrong type: composition refused it
        raise InputError(source, composition_error_line(err)) from None
    except OmegaConfBaseException as err:
        raise InputError(source, _one_line(err)) from None


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _progress(total: int, desc: str):
    from tqdm import tqdm

    # disable=None: a bar on a terminal, silence in logs and tests.
    return tqdm(total=total, desc=desc, unit="step", disable=None, file=sys.stderr)


# ---- marstrav label ------------------------------------------------------------------


def _topics(cfg, args):
    from hydra.utils import instantiate

    topics = instantiate(cfg.topics)
    given = {
        "imu": args.imu_topic,
        "lidar": args.lidar_topic,
        "odometry": args.odom_topic,
        "camera": getattr(args, "camera_topic", None),
        "camera_info": getattr(args, "camera_info_topic", None),
    }
    return dataclasses.replace(topics, **{k: v for k, v in given.items() if v is not None})


def _tc_config(cfg):
    from marstrav.config_types import to_typed
    from marstrav.configs.labels import LabelsConfig

    return to_typed(cfg.labels, LabelsConfig, "labels")


def _poses(bag: Path, topics, cfg, source: str):
    """Base poses in the odometry frame: KISS-ICP over the LiDAR, or the odometry topic."""
    from marstrav.io.bags import read_odometry

    if source == "odom":
        poses = read_odometry(bag, topics.odometry)
        if len(poses.stamp_ns) == 0:
            raise InputError(bag, f"no messages on {topics.odometry}")
        return poses
    try:
        from marstrav.odometry import trajectory_for_labels
    except ImportError as err:
        raise InputError(
            "--poses kiss_icp",
            f"KISS-ICP odometry is not available ({_one_line(err)}); use --poses odom with --odom-topic",
        ) from None
    # The odometry group (frames, KISS-ICP settings) with the source this option chose.
    odometry_cfg = {**(cfg.get("odometry") or {}), "source": "kiss_icp"}
    try:
        return trajectory_for_labels(bag, topics, odometry_cfg)
    except (ValueError, TypeError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError("conf/odometry", _one_line(err)) from None


def default_normalizer_path(cfg) -> Path:
    """Where the labels stage stores the training-route normaliser (relative: to the repo)."""
    from marstrav.config import REPO_ROOT
    from marstrav.layout import Layout

    path = Layout.from_paths(cfg.paths).tc_normalizer
    return path if path.is_absolute() else REPO_ROOT / path


def _load_normalizer(path: Path):
    from marstrav.labels.normalize import TCNormalizer

    try:
        return TCNormalizer.from_dict(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError) as err:
        raise InputError(path, f"cannot read the TC normaliser: {_one_line(err)}") from None


def _normalizer(args, cfg, cells):
    """(normaliser, where it came from): --normalizer, else the stored one, else fitted here."""
    from marstrav.labels.normalize import TCNormalizer

    if args.normalizer is not None:
        return _load_normalizer(args.normalizer), str(args.normalizer)
    stored = default_normalizer_path(cfg)
    if stored.exists():
        return _load_normalizer(stored), str(stored)
    print(
        f"warning: no stored TC normaliser at {stored}; fitting one on this bag's {len(cells)} cells, "
        "so tc is relative to this bag only (pass --normalizer for the training scale)",
        file=sys.stderr,
    )
    try:
        return TCNormalizer.fit(cells.tc_raw, tuple(cfg.labels.normalize.percentiles)), "fitted on this bag"
    except ValueError as err:
        raise InputError(args.bag, f"{_one_line(err)}; pass --normalizer") from None


def _write_outputs(out_dir: Path, writers: dict) -> None:
    """All files or none: each is written to a temporary name, then all are renamed; a
    rename that fails puts back what was there before."""
    import os

    tmps = {name: out_dir / f".{name}.tmp{os.getpid()}{Path(name).suffix}" for name in writers}
    backups = {name: out_dir / f".{name}.bak{os.getpid()}" for name in writers}
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for name, write in writers.items():
            write(tmps[name])
        for name in writers:
            if (out_dir / name).is_dir():
                raise InputError(out_dir / name, "is a directory, so the output of that name cannot be written")
        _swap_in(out_dir, tmps, backups)
    except OSError as err:
        raise InputError(out_dir, f"cannot write the outputs: {_one_line(err)}") from None
    finally:
        for tmp in (*tmps.values(), *backups.values()):
            tmp.unlink(missing_ok=True)


def _swap_in(out_dir: Path, tmps: dict, backups: dict) -> None:
    import os

    moved_aside, placed = [], []
    try:
        for name in tmps:
            if (out_dir / name).exists():
                os.replace(out_dir / name, backups[name])
                moved_aside.append(name)
        for name, tmp in tmps.items():
            os.replace(tmp, out_dir / name)
            placed.append(name)
    except OSError:
        for name in placed:
            (out_dir / name).unlink(missing_ok=True)
        for name in moved_aside:
            os.replace(backups[name], out_dir / name)
        raise


def _label_outputs(args, labels, tc, poses, normalizer, normalizer_source, topics, config) -> dict:
    import numpy as np

    from marstrav.labels.from_bag import tc_cells_csv
    from marstrav.labels.maps import save_label_map_png

    cells = labels.cells
    summary = {
        "bag": str(args.bag),
        "poses": args.poses,
        "topics": dataclasses.asdict(topics),
        "labels": dataclasses.asdict(config),
        "normalizer": {"source": normalizer_source, **normalizer.to_dict()},
        "report": labels.report,
    }
    title = f"{args.bag.name}: {len(cells)} cells, tc normalised ({normalizer_source})"
    path_xy = poses.position[:, :2]
    path_xy = path_xy[np.isfinite(path_xy).all(axis=1)]  # the labels skip non-finite poses; so does the figure
    return {
        "tc_cells.csv": lambda tmp: tmp.write_text(tc_cells_csv(cells, tc)),
        "tc_map.png": lambda tmp: save_label_map_png(
            tmp, cells.x_m, cells.y_m, tc, cells.cell_size_m, path_xy, title, "tc (normalised)"
        ),
        "label_report.json": lambda tmp: tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n"),
    }


def run_label(args) -> int:
    """TC cells of one bag -> DIR/tc_cells.csv, DIR/tc_map.png, DIR/label_report.json."""
    from marstrav.labels.from_bag import label_bag, report_line

    cfg = _compose(args.config_override)
    config = _tc_config(cfg)
    topics = _topics(cfg, args)
    with _progress(4, "marstrav label") as bar:
        bar.set_postfix_str(f"poses ({args.poses})")
        poses = _poses(args.bag, topics, cfg, args.poses)
        bar.update()
        bar.set_postfix_str("IMU cells")
        bandwidth_s = float(cfg.labels.pose_smoothing.bandwidth_s)
        labels = label_bag(args.bag, topics, config, poses, bandwidth_s)
        labels.report["pose_bandwidth_s"] = bandwidth_s
        bar.update()
        normalizer, source = _normalizer(args, cfg, labels.cells)
        tc = normalizer.apply(labels.cells.tc_raw)
        bar.update()
        bar.set_postfix_str("writing")
        _write_outputs(args.out, _label_outputs(args, labels, tc, poses, normalizer, source, topics, config))
        bar.update()
    print(f"{args.bag}: {report_line(labels.report)}")
    print(f"wrote {args.out / 'tc_cells.csv'}, {args.out / 'tc_map.png'}, {args.out / 'label_report.json'}")
    return 0


def _add_label_command(commands) -> None:
    p = commands.add_parser(
        "label",
        help="IMU traversability-cost labels of one ROS 2 bag",
        description="Per 0.2 m cell of the trajectory, the paper's IMU traversability cost (conf/labels): "
        "DIR/tc_cells.csv (x, y, tc_raw, tc, n_samples; cell centres in m, odometry frame), "
        "DIR/tc_map.png and DIR/label_report.json (counts of dropped samples, config used).",
    )
    p.add_argument("bag", type=Path, metavar="BAG", help="rosbag2 directory (or the .mcap file inside it)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--imu-topic", metavar="T", help="sensor_msgs/Imu topic (default: conf/topics imu)")
    p.add_argument(
        "--lidar-topic", metavar="T", help="PointCloud2 topic for --poses kiss_icp (default: conf/topics lidar)"
    )
    p.add_argument(
        "--odom-topic", metavar="T", help="nav_msgs/Odometry topic for --poses odom (default: conf/topics odometry)"
    )
    p.add_argument(
        "--poses",
        choices=("kiss_icp", "odom"),
        default="kiss_icp",
        help="trajectory: KISS-ICP over the LiDAR (default) or the odometry topic",
    )
    p.add_argument(
        "--normalizer",
        type=Path,
        metavar="PATH",
        help="TC normaliser JSON of the training routes (default: the labels stage's "
        "<paths.labels>/tc_normalizer.json if it exists, else fitted on this bag with a warning)",
    )
    p.add_argument(
        "--config-override",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="Hydra override of the project config, e.g. labels.eps_m=0.001 labels.include_gravity=false",
    )
    p.set_defaults(run=run_label)


# ---- marstrav predict ----------------------------------------------------------------


def _bag_folder(bag: Path) -> Path:
    """The rosbag2 folder of BAG (the folder itself, or the .mcap file inside it)."""
    if bag.is_file() and bag.suffix == ".mcap" and (bag.parent / "metadata.yaml").is_file():
        return bag.parent
    return bag


def _predict_outputs(args, prediction, network, variant, model, poses, topics, options, overrides) -> dict:
    import shutil

    from marstrav.predict import BAG_NAME
    from marstrav.predict.figure import save_costmap_strip

    counts, grid, stamps = prediction.counts, network.grid, prediction.stamps_ns
    encoder = network.image_encoder
    summary = {
        "bag": str(args.bag),
        "model": str(model),
        "variant": variant,
        "image_encoder": None if encoder is None else encoder.describe(),
        "config_overrides": overrides,
        "poses": args.poses,
        "frames": {"odom": poses.frame_id.lstrip("/"), "base": poses.child_frame_id.lstrip("/")},
        "topics": {**dataclasses.asdict(topics), "costmap": options.costmap_topic},
        "options": {"every": options.every, "max_frames": options.max_frames, "only_observed": options.only_observed},
        "bev_grid": dataclasses.asdict(grid),
        "costmaps": len(stamps),
        "first_stamp_ns": stamps[0],
        "last_stamp_ns": stamps[-1],
        "mean_cost": round(prediction.mean_cost, 3) if prediction.cost_cells else None,  # known cells, 0..100
        "scans": {
            "on_topic": prediction.n_scans,
            "read": counts.scans,
            "strided_out": counts.strided_out,
            "skipped_pose_not_covered": counts.skipped_pose,
            "skipped_no_camera_frame": counts.skipped_camera,
        },
    }
    title = f"{args.bag.name}: {variant} ({model.uri or model.path.name}), {len(stamps)} costmaps"
    return {
        f"{BAG_NAME}.mcap": lambda tmp: shutil.move(prediction.bag_dir / f"{BAG_NAME}.mcap", tmp),
        "metadata.yaml": lambda tmp: shutil.move(prediction.bag_dir / "metadata.yaml", tmp),
        f"{BAG_NAME}.png": lambda tmp: save_costmap_strip(prediction.strip, grid, tmp, title),
        "predict_report.json": lambda tmp: tmp.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n"),
    }


def run_predict(args) -> int:
    """Costmaps of one bag -> OUT/costmaps.mcap (+ metadata.yaml), OUT/costmaps.png,
    OUT/predict_report.json."""
    import tempfile

    from marstrav.models.variants import variant_names
    from marstrav.predict import (
        ModelSource,
        PredictOptions,
        check_bag_topics,
        checkpoint_path,
        checkpoint_variant,
        is_mlflow_uri,
        load_costmap_network,
        mlflow_model,
        predict_bag,
    )

    options = PredictOptions(every=args.every, max_frames=args.max_frames, only_observed=args.only_observed)
    checkpoint = None if is_mlflow_uri(args.model) else checkpoint_path(args.model)
    overrides = [*args.config_override, *args.overrides]
    cfg = _compose(overrides)
    topics = _topics(cfg, args)
    bag = _bag_folder(args.bag)
    needs = {
        "lidar": "--lidar-topic",
        "camera": "--camera-topic",
        "camera_info": "--camera-info-topic",
        "tf_static": "topics.tf_static=T",
    }
    if args.poses == "odom":
        needs["odometry"] = "--odom-topic"
    n_scans = check_bag_topics(bag, topics, needs)
    with tempfile.TemporaryDirectory(prefix="marstrav-model-") as model_dir:  # a downloaded MLflow model
        model = mlflow_model(args.model, cfg, model_dir) if checkpoint is None else ModelSource(checkpoint)
        variant = checkpoint_variant(model.path, variant_names(cfg), args.variant, model.variant)
        network = load_costmap_network(cfg, model.path, variant, model.network_config)
    if network.image_encoder_pretrained is False:
        print(
            f"warning: the {variant} network's image encoder is a random init (image_encoder="
            f"{network.image_encoder.name}): its image features carry no pretrained semantics",
            file=sys.stderr,
        )
    poses = _poses(bag, topics, cfg, args.poses)
    scratch_root = args.out.parent if args.out.parent.is_dir() else None  # same disk as OUT: moves are renames
    with tempfile.TemporaryDirectory(prefix=f".{args.out.name}.predict-", dir=scratch_root) as scratch:
        prediction = predict_bag(bag, network, poses, cfg, topics, options, Path(scratch), n_scans)
        writers = _predict_outputs(args, prediction, network, variant, model, poses, topics, options, overrides)
        _write_outputs(args.out, writers)
    print(
        f"{args.bag}: {len(prediction.stamps_ns)} costmaps from {prediction.n_scans} scans "
        f"({variant}, every {options.every}), mean cost {prediction.mean_cost:.1f}"
    )
    print(f"wrote {', '.join(str(args.out / name) for name in writers)}")
    return 0


def _add_predict_command(commands) -> None:
    p = commands.add_parser(
        "predict",
        help="costmaps of one ROS 2 bag from a trained checkpoint",
        description="The trained network over each LiDAR frame of a bag (inputs built as the dataset stage "
        "builds them): OUT/costmaps.mcap (a rosbag2 bag with OUT/metadata.yaml: nav_msgs/OccupancyGrid on "
        "/costmap, cost = round(100 TC), -1 unknown, in the base frame; /tf odom -> base; the predicted "
        "LiDAR scans; /tf_static), OUT/costmaps.png and OUT/predict_report.json. Hydra overrides of the "
        "config go after --: compose the config the checkpoint was trained with, e.g. "
        "`marstrav predict BAG --model CKPT --out OUT -- experiment=smoke`.",
    )
    p.add_argument("bag", type=Path, metavar="BAG", help="rosbag2 directory (or the .mcap file inside it)")
    p.add_argument(
        "--model",
        required=True,
        metavar="CKPT",
        help="a training checkpoint (e.g. data/models/full/checkpoints/best.ckpt) or one of the "
        "MLflow model URIs models:/marstrav-costmap@<variant>, runs:/<run id>/model (from the "
        "store of MLFLOW_TRACKING_URI, else tracking.uri)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="OUT", help="output directory")
    p.add_argument(
        "--variant",
        metavar="NAME",
        help="the variant (variants.<NAME>) the checkpoint was trained as (default: the variant an MLflow model "
        "was logged as, else the <variant> folder of data/models/<variant>/checkpoints/, "
        "else full)",
    )
    p.add_argument("--lidar-topic", metavar="T", help="PointCloud2 topic (default: conf/topics lidar)")
    p.add_argument("--camera-topic", metavar="T", help="Image or CompressedImage topic (default: conf/topics camera)")
    p.add_argument("--camera-info-topic", metavar="T", help="CameraInfo topic (default: conf/topics camera_info)")
    p.add_argument(
        "--imu-topic", metavar="T", help="sensor_msgs/Imu topic for --poses kiss_icp (default: conf/topics imu)"
    )
    p.add_argument(
        "--odom-topic", metavar="T", help="nav_msgs/Odometry topic for --poses odom (default: conf/topics odometry)"
    )
    p.add_argument(
        "--poses",
        choices=("kiss_icp", "odom"),
        default="kiss_icp",
        help="odometry for deskewing and sweep accumulation, and for /tf: KISS-ICP over the LiDAR "
        "(default) or the odometry topic",
    )
    p.add_argument("--every", type=int, default=1, metavar="N", help="predict every N-th LiDAR scan (default 1)")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N predicted frames")
    p.add_argument(
        "--only-observed",
        action="store_true",
        help="cells holding no input point are unknown (-1) instead of the network's cost",
    )
    p.add_argument(
        "--config-override",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="Hydra override of the project config (the same as after --)",
    )
    p.set_defaults(run=run_predict, overrides=[])


# ---- entry point -------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marstrav", description="Commands on a user's own rover files.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_label_command(commands)
    _add_predict_command(commands)
    return parser


def _split_overrides(argv: list[str]) -> tuple[list[str], list[str]]:
    """(options, Hydra overrides after the first --): argparse cannot take a trailing
    positional list after options (it has matched it, empty, with BAG already)."""
    if "--" not in argv:
        return argv, []
    cut = argv.index("--")
    return argv[:cut], argv[cut + 1 :]


def main(argv: list[str] | None = None) -> int:
    """Console entry point (pyproject: marstrav = marstrav.cli:main); returns the exit code."""
    parser = build_parser()
    options, overrides = _split_overrides(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(options)
    if overrides:
        if not hasattr(args, "overrides"):
            parser.error(f"{args.command} takes no overrides after --; use --config-override")
        args.overrides = overrides
    try:
        return args.run(args)
    except InputError as err:
        print(f"error: {_one_line(err)}", file=sys.stderr)
        return EXIT_INPUT_ERROR


if __name__ == "__main__":
    sys.exit(main())
