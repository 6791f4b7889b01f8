"""A terrain's ``manifest.json``: the bags the simulate stage recorded, and what each one is.

The bag seam is the bags plus this file. Every stage after simulate reads it through
`read_manifest` / `ok_segments`; simulate writes it with `write_manifest` (atomic,
key-sorted JSON). A user with their own bags writes one too::

    {"terrain": "rocky", "segments": [
        {"route_id": "r1", "base_route_id": "r1", "split": "train", "speed_mps": 0.6,
         "length_m": 4.75, "status": "ok", "bag": "r1"}, ...]}

(`bag`: the folder name beside the manifest; null when the segment failed). The
simulator adds its own facts (`unit_coverage`, `reason`, `sim_time_s`, `distance_m`,
`counts`), optional here. A file that is missing, not JSON or breaks these rules is an
`InputError` naming the file and the first fault.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from marstrav.errors import InputError
from marstrav.io.files import write_json

SPLITS = ("train", "val", "test")  # by route: what the model learns from, selects on, is scored on
STATUSES = ("ok", "failed")


@dataclass(frozen=True)
class Segment:
    """One planned segment: a drive of one route at one speed, and its bag when it is ok."""

    terrain: str
    route_id: str
    base_route_id: str  # the route driven; segments at other speeds share it
    split: str  # one of SPLITS
    speed_mps: float
    length_m: float
    status: str  # one of STATUSES
    bag: str | None  # folder name beside the manifest; None unless ok
    reason: str | None = None  # why a failed segment failed
    unit_coverage: dict | None = None  # terrain unit -> share of the route
    sim_time_s: float | None = None
    distance_m: float | None = None
    counts: dict | None = None  # messages per stream

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Manifest:
    """A terrain's segments, in the order the file lists them (simulate: by route id)."""

    terrain: str
    segments: tuple[Segment, ...]
    unit_coverage: dict | None = None  # per split: terrain unit -> share (the route plan's)
    unit_share_drivable: dict | None = None
    path: Path | None = field(default=None, compare=False)  # where it was read from

    def ok_segments(self) -> list[Segment]:
        return [s for s in self.segments if s.ok]

    def to_dict(self) -> dict:
        return {
            "terrain": self.terrain,
            "unit_coverage": self.unit_coverage,
            "unit_share_drivable": self.unit_share_drivable,
            "segments": [s.to_dict() for s in self.segments],
        }


# ---- reading ------------------------------------------------------------------------

_REQUIRED = ("route_id", "split", "speed_mps", "length_m", "status", "bag")
_NUMBERS = ("speed_mps", "length_m", "sim_time_s", "distance_m")


def read_manifest(path: str | Path) -> Manifest:
    """The manifest at `path`; InputError (path, first fault) when missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "missing: run the simulate stage first")
    try:
        payload = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(path, f"not a readable JSON manifest ({' '.join(str(err).split())})") from None
    return manifest_from_dict(payload, path)


def manifest_from_dict(payload: object, path: str | Path | None = None) -> Manifest:
    """A manifest from its parsed JSON; InputError naming `path` and the first fault."""
    if not isinstance(payload, Mapping) or not isinstance(payload.get("segments"), list):
        raise InputError(path, "not a manifest: expected an object with a 'segments' list")
    terrain = payload.get("terrain")
    if terrain is None and path is not None:
        terrain = Path(path).parent.name  # data/bags/<terrain>/manifest.json
    segments = tuple(_segment(entry, index, str(terrain), path) for index, entry in enumerate(payload["segments"]))
    return Manifest(
        str(terrain),
        segments,
        payload.get("unit_coverage"),
        payload.get("unit_share_drivable"),
        Path(path) if path is not None else None,
    )


def _segment(entry: object, index: int, terrain: str, path) -> Segment:
    if not isinstance(entry, Mapping):
        raise InputError(path, f"segment {index}: expected an object, got {type(entry).__name__}")
    name = entry.get("route_id", index)
    missing = [key for key in _REQUIRED if key not in entry]
    if missing:
        raise InputError(path, f"segment {name}: missing {', '.join(missing)}")
    known = {f.name for f in fields(Segment)}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise InputError(path, f"segment {name}: unknown keys {unknown}")
    for key in _NUMBERS:
        value = entry.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise InputError(path, f"segment {name}: {key} must be a number, got {value!r}")
    if entry["split"] not in SPLITS:
        raise InputError(path, f"segment {name}: split {entry['split']!r} is not one of {SPLITS}")
    if entry["status"] not in STATUSES:
        raise InputError(path, f"segment {name}: status {entry['status']!r} is not one of {STATUSES}")
    if entry["status"] == "ok" and not (isinstance(entry["bag"], str) and entry["bag"]):
        raise InputError(path, f"segment {name} is ok but names no bag")
    values = {"terrain": terrain, "base_route_id": entry["route_id"], **entry}
    return Segment(**{**values, "route_id": str(values["route_id"]), "base_route_id": str(values["base_route_id"])})


def ok_segments(path: str | Path) -> list[Segment]:
    """The segments of the manifest at `path` that have a bag; InputError when there is none."""
    segments = read_manifest(path).ok_segments()
    if not segments:
        raise InputError(path, "no segment was recorded successfully")
    return segments


# ---- writing ------------------------------------------------------------------------


def write_manifest(path: str | Path, manifest: Manifest) -> Path:
    """manifest.json, key-sorted, written under a temporary name first."""
    return write_json(path, manifest.to_dict())
