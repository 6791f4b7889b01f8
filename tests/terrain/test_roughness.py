"""Per-unit micro-relief: each unit gets its own RMS height, blended at boundaries."""

import numpy as np
import pytest

from marstrav.errors import InputError
from marstrav.terrain.product import TERRAIN_UNITS
from marstrav.terrain.roughness import UnitRoughness, units_differ_in_appearance_only
from marstrav.terrain.texture import BEDROCK, REGOLITH, SAND

RMS = {"bedrock": 0.03, "regolith": 0.01, "sand": 0.0, "rock": 0.02}


def _halves(first: int, second: int, n: int = 400) -> np.ndarray:
    classes = np.full((n, n), first, dtype=np.uint8)
    classes[:, n // 2 :] = second
    return classes


def test_each_unit_gets_its_rms_height_away_from_boundaries():
    classes = _halves(BEDROCK, SAND)
    relief = UnitRoughness(RMS, correlation_m=0.1, blend_m=0.2).relief_m(classes, 0.05, np.random.default_rng(0))
    # 2 m (40 cells) from the boundary the blend (sigma 4 cells) has fully decayed
    assert relief[:, :160].std() == pytest.approx(0.03, rel=0.1)
    assert np.abs(relief[:, 240:]).max() < 1e-6  # sand: smooth


def test_blend_has_no_cliff_at_a_unit_boundary():
    amplitude = UnitRoughness(RMS, blend_m=0.2).amplitude_m(_halves(BEDROCK, REGOLITH, 40), 0.05)
    row = amplitude[20]
    # the midpoint of a Gaussian-blurred step is the mean of the two sides
    assert (row[19] + row[20]) / 2 == pytest.approx(0.02, abs=1e-4)
    assert np.all(np.diff(row) <= 1e-12) and np.max(np.abs(np.diff(row))) < 0.004  # monotone, < 0.4 cm per cell


def test_same_seed_same_relief_and_zero_roughness_adds_nothing():
    classes = _halves(REGOLITH, BEDROCK, 64)
    a = UnitRoughness(RMS).relief_m(classes, 0.05, np.random.default_rng(3))
    b = UnitRoughness(RMS).relief_m(classes, 0.05, np.random.default_rng(3))
    assert np.array_equal(a, b)
    flat = UnitRoughness(dict.fromkeys(TERRAIN_UNITS, 0.0)).relief_m(classes, 0.05, np.random.default_rng(3))
    assert not flat.any()


@pytest.mark.parametrize("rms", [{"bedrock": 0.03}, {**RMS, "sand": -0.01}])
def test_bad_roughness_config_is_refused(rms):
    with pytest.raises(InputError, match="roughness"):
        UnitRoughness(rms)


def test_units_differ_in_appearance_only_unless_some_terrain_gives_them_different_relief():
    target = "marstrav.terrain.roughness.UnitRoughness"
    rough = {"_target_": target, "rms_m": {"bedrock": 0.015, "regolith": 0.0, "sand": 0.0, "rock": 0.0}}
    smooth = {"_target_": target, "rms_m": {"bedrock": 0.0, "regolith": 0.0, "sand": 0.0, "rock": 0.0}}
    uniform = {"_target_": target, "rms_m": {"bedrock": 0.01, "regolith": 0.01, "sand": 0.01, "rock": 0.01}}
    assert not units_differ_in_appearance_only({"a": {"roughness": None}, "b": {"roughness": rough}})
    assert units_differ_in_appearance_only({"a": {"roughness": None}, "b": {"roughness": smooth}})
    # Every unit equally rough: the wheels cannot tell them apart either.
    assert units_differ_in_appearance_only({"a": {"roughness": uniform}})
    assert units_differ_in_appearance_only({"a": {}})
    assert units_differ_in_appearance_only(None)
