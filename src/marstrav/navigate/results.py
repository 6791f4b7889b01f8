"""What one closed-loop drive produced: the record the navigate stage writes per drive.

One record per (terrain, pair, source). The stage writes them, in a fixed order, to
``<paths.data>/navigate/drives.json`` (``{"drives": [record, ...]}``); the report
(`marstrav.navigate.report`) and the figure read them back with `read_drives`.

Metrics are measured from the drive's own bag, with the TC formula and poses of the
labels (`realised_tc`), and from the simulator's ground truth (path, success).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from marstrav.errors import InputError

STATUSES = ("ok", "failed")  # failed: stuck, flipped, left the map, timed out, lost


@dataclass(frozen=True)
class DriveRecord:
    terrain: str
    pair_id: str  # e.g. "plains-nav00"; one start-goal pair, driven once per source
    source: str  # costmap source: constant | oracle | geometric | full | no_color | no_image_encoder
    success: bool  # ground truth within navigate.goal_tolerance_m of the goal before the timeout
    status: str  # STATUSES
    reason: str | None  # why it failed, one line; None on success
    realised_tc: float | None  # mean normalised TC over the 0.2 m cells the drive labels; None: no cell
    n_tc_cells: int  # cells behind realised_tc
    path_length_m: float  # ground-truth distance driven
    time_s: float  # simulated time from start to the end of the drive
    straight_line_m: float  # start to goal
    final_goal_error_m: float  # ground-truth distance to the goal at the end
    n_replans: int
    start_xy_m: tuple[float, float]  # map frame (the terrain's DTM)
    goal_xy_m: tuple[float, float]
    path_xy_m: list[tuple[float, float]]  # ground-truth path, map frame, one point per ~0.2 m
    bag: str  # the drive's bag folder, relative to <paths.data>/navigate

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    def to_dict(self) -> dict:
        out = asdict(self)
        out["start_xy_m"], out["goal_xy_m"] = list(self.start_xy_m), list(self.goal_xy_m)
        out["path_xy_m"] = [list(p) for p in self.path_xy_m]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> DriveRecord:
        names = {f.name for f in fields(cls)}
        unknown, missing = set(data) - names, names - set(data)
        if unknown or missing:
            raise ValueError(f"drive record: unknown keys {sorted(unknown)}, missing {sorted(missing)}")
        values = dict(data)
        values["start_xy_m"] = tuple(values["start_xy_m"])
        values["goal_xy_m"] = tuple(values["goal_xy_m"])
        values["path_xy_m"] = [tuple(p) for p in values["path_xy_m"]]
        return cls(**values)


def read_drives(path: str | Path) -> list[DriveRecord]:
    """The drive records of a ``drives.json``; one-line InputError when it is missing or malformed."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        return [DriveRecord.from_dict(d) for d in data["drives"]]
    except FileNotFoundError:
        raise InputError(path, "no such file: run the navigate stage first") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise InputError(path, f"not a drives file: {err}") from None
