"""marstrav.io.manifest: the bags' manifest.json, typed, round-tripped, refused when bad."""

import json

import pytest

from marstrav.errors import InputError
from marstrav.io.manifest import (
    SPLITS,
    Manifest,
    Segment,
    manifest_from_dict,
    ok_segments,
    read_manifest,
    write_manifest,
)

# As the simulate stage writes it (one ok segment, one failed), keys as in data/bags/rocky/manifest.json.
OK = {
    "terrain": "rocky",
    "route_id": "rocky-seg0001",
    "base_route_id": "rocky-seg0001",
    "split": "train",
    "speed_mps": 0.6,
    "length_m": 4.749938840237731,
    "status": "ok",
    "bag": "rocky-seg0001",
    "reason": None,
    "unit_coverage": {"bedrock": 0.37105263157894736, "regolith": 0.6289473684210526},
    "sim_time_s": 8.26,
    "distance_m": 4.451,
    "counts": {"camera": 42, "imu": 1653, "lidar": 82, "odometry": 414},
}
FAILED = {
    **OK,
    "route_id": "rocky-seg0002-v0.9",
    "base_route_id": "rocky-seg0002",
    "split": "test",
    "speed_mps": 0.9,
    "status": "failed",
    "bag": None,
    "reason": "tilt 41.2 deg > 35 deg",
}
PAYLOAD = {
    "terrain": "rocky",
    "unit_coverage": {"train": {"sand": 0.1}},
    "unit_share_drivable": {"test": {}},
    "segments": [OK, FAILED],
}


def _write(path, payload):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(payload if isinstance(payload, str) else json.dumps(payload))
    return path


def test_segments_are_typed_and_in_file_order(tmp_path):
    manifest = read_manifest(_write(tmp_path / "rocky" / "manifest.json", PAYLOAD))
    assert [s.route_id for s in manifest.segments] == ["rocky-seg0001", "rocky-seg0002-v0.9"]
    first, second = manifest.segments
    assert (first.split, first.speed_mps, first.length_m, first.bag, first.ok) == (
        "train",
        0.6,
        4.749938840237731,
        "rocky-seg0001",
        True,
    )
    assert (second.base_route_id, second.bag, second.ok, second.reason) == (
        "rocky-seg0002",
        None,
        False,
        "tilt 41.2 deg > 35 deg",
    )
    assert manifest.ok_segments() == [first]
    assert ok_segments(manifest.path) == [first]
    assert SPLITS == ("train", "val", "test")


def test_write_then_read_is_the_same_manifest_and_the_same_bytes(tmp_path):
    manifest = manifest_from_dict(PAYLOAD)
    path = write_manifest(tmp_path / "rocky" / "manifest.json", manifest)
    assert read_manifest(path) == manifest
    # key-sorted JSON with a newline: the bytes the simulate stage has always written
    assert path.read_text() == json.dumps(PAYLOAD, indent=2, sort_keys=True) + "\n"
    assert [p.name for p in path.parent.iterdir()] == ["manifest.json"]  # no temporary left


def test_a_users_minimal_manifest_reads_with_defaults(tmp_path):
    entry = {"route_id": "r1", "split": "val", "speed_mps": 1, "length_m": 3.5, "status": "ok", "bag": "r1"}
    (segment,) = read_manifest(_write(tmp_path / "mine" / "manifest.json", {"segments": [entry]})).segments
    # the terrain is the manifest's folder, the route its own base route
    assert segment == Segment("mine", "r1", "r1", "val", 1, 3.5, "ok", "r1")


@pytest.mark.parametrize(
    "payload, cause",
    [
        ("{not json", r"not a readable JSON manifest \(Expecting property name"),
        ({"terrain": "rocky"}, r"not a manifest: expected an object with a 'segments' list"),
        ({"segments": ["r1"]}, r"segment 0: expected an object, got str"),
        (
            {"segments": [{k: v for k, v in OK.items() if k not in ("split", "bag")}]},
            r"segment rocky-seg0001: missing split, bag",
        ),
        (
            {"segments": [{**OK, "split": "training"}]},
            r"segment rocky-seg0001: split 'training' is not one of \('train', 'val', 'test'\)",
        ),
        (
            {"segments": [{**OK, "status": "done"}]},
            r"segment rocky-seg0001: status 'done' is not one of \('ok', 'failed'\)",
        ),
        ({"segments": [{**OK, "bag": None}]}, r"segment rocky-seg0001 is ok but names no bag"),
        ({"segments": [{**OK, "speed_mps": "fast"}]}, r"segment rocky-seg0001: speed_mps must be a number, got 'fast'"),
        ({"segments": [{**OK, "spped_mps": 0.6}]}, r"segment rocky-seg0001: unknown keys \['spped_mps'\]"),
    ],
)
def test_a_bad_manifest_is_one_line_naming_the_file(tmp_path, payload, cause):
    path = _write(tmp_path / "rocky" / "manifest.json", payload)
    with pytest.raises(InputError, match=f"^{path}: {cause}") as caught:
        read_manifest(path)
    assert "\n" not in str(caught.value)


def test_a_missing_manifest_or_one_without_a_bag_says_what_to_do(tmp_path):
    with pytest.raises(InputError, match=r"manifest.json: missing: run the simulate stage first$"):
        ok_segments(tmp_path / "rocky" / "manifest.json")
    path = _write(tmp_path / "rocky" / "manifest.json", {"segments": [FAILED]})
    with pytest.raises(InputError, match=f"^{path}: no segment was recorded successfully$"):
        ok_segments(path)


def test_manifest_is_frozen():
    manifest = manifest_from_dict(PAYLOAD)
    with pytest.raises(AttributeError):
        manifest.segments[0].split = "test"
    assert isinstance(manifest, Manifest) and manifest.path is None
