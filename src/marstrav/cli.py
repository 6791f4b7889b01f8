"""`marstrav ...`: one-off commands on a user's own files (not pipeline stages).

    marstrav label BAG --out DIR [--imu-topic T] [--lidar-topic T] [--odom-topic T]
                   [--poses kiss_icp|odom] [--normalizer PATH] [--config-override KEY=VALUE ...]

Parameters come from the project config (`conf/`, composed by `marstrav.config.compose`),
so labels made here follow conf/labels exactly as the pipeline does; options and
``--config-override`` change it for this run only. Bad input ends with exit code 2 and
one line ``error: <file>: <cause>``; outputs are written only when everything worked,
each under a temporary name first.

`label` choices where a user's bag leaves room:

- tc (normalised): with ``--normalizer PATH``; else the training-route normaliser the
  labels stage stores (``paths.tc_normalizer`` if set, else
  ``<paths.data>/labels/tc_normalizer.json``, relative to the repository), so a user's
  cells share the training scale; else, with a warning, one fitted on this bag's own
  cells (then tc only ranks the cells of this bag).
- ``--poses odom`` takes the odometry topic's child frame as the base frame and its
  frame as the odometry frame of the cell centres; ``--poses kiss_icp`` (the pipeline's
  default) runs `marstrav.odometry.trajectory_for_labels` with conf/odometry.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from marstrav.errors import InputError

EXIT_INPUT_ERROR = 2
NORMALIZER_FILE = "labels/tc_normalizer.json"  # under paths.data, unless paths.tc_normalizer is set


# ---- shared steps ------------------------------------------------------------------


def _compose(overrides: list[str]):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from marstrav.config import CONF_DIR, compose

    try:
        return compose(overrides)
    except (HydraException, OmegaConfBaseException) as err:
        # blame the overrides only when there are some
        raise InputError("--config-override" if overrides else CONF_DIR, _one_line(err)) from None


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
    given = {"imu": args.imu_topic, "lidar": args.lidar_topic, "odometry": args.odom_topic}
    return dataclasses.replace(topics, **{k: v for k, v in given.items() if v is not None})


def _tc_config(cfg):
    from marstrav.labels.tc import TCConfig

    try:
        return TCConfig.from_mapping(cfg.labels)
    except (ValueError, TypeError) as err:
        raise InputError("conf/labels", _one_line(err)) from None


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
        raise InputError("--poses kiss_icp", f"KISS-ICP odometry is not available ({_one_line(err)}); "
                         "use --poses odom with --odom-topic") from None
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

    path = Path(cfg.paths.get("tc_normalizer") or Path(cfg.paths.data) / NORMALIZER_FILE)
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
    print(f"warning: no stored TC normaliser at {stored}; fitting one on this bag's {len(cells)} cells, "
          "so tc is relative to this bag only (pass --normalizer for the training scale)", file=sys.stderr)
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
    p.add_argument("--lidar-topic", metavar="T", help="PointCloud2 topic for --poses kiss_icp (default: conf/topics lidar)")
    p.add_argument("--odom-topic", metavar="T", help="nav_msgs/Odometry topic for --poses odom (default: conf/topics odometry)")
    p.add_argument("--poses", choices=("kiss_icp", "odom"), default="kiss_icp",
                   help="trajectory: KISS-ICP over the LiDAR (default) or the odometry topic")
    p.add_argument("--normalizer", type=Path, metavar="PATH",
                   help="TC normaliser JSON of the training routes (default: the labels stage's "
                        f"<paths.data>/{NORMALIZER_FILE} if it exists, else fitted on this bag with a warning)")
    p.add_argument("--config-override", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                   help="Hydra override of the project config, e.g. labels.eps_m=0.001 labels.include_gravity=false")
    p.set_defaults(run=run_label)


# ---- entry point -------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marstrav", description="Commands on a user's own rover files.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_label_command(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Console entry point (pyproject: marstrav = marstrav.cli:main); returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except InputError as err:
        print(f"error: {_one_line(err)}", file=sys.stderr)
        return EXIT_INPUT_ERROR


if __name__ == "__main__":
    sys.exit(main())
