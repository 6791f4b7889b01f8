"""Acceptance: the generated terrain's statistics, measured on the written dtm.tif
(and rock bodies), match the configured ones; same seed, same bytes."""

import hashlib

import pytest
from hydra.utils import instantiate

from marstrav.config import compose
from marstrav.terrain.dtm import read_terrain, write_terrain
from marstrav.terrain.rocks import cumulative_fractional_area
from marstrav.terrain.stage import measure


def _terrain_cfg(name, **overrides):
    extra = [f"terrains.{name}.{k}={v}" for k, v in overrides.items()]
    cfg = compose(["world.extent_m=32", "world.resolution_m=0.05", *extra])
    return cfg.terrains[name]


@pytest.mark.parametrize("name,slope_deg,k", [("plains", 2.5, 0.07), ("rocky", 3.5, 0.1)])
def test_measured_statistics_match_the_configured_ones(tmp_path, name, slope_deg, k):
    # without unit roughness: a DTM top-hat cannot tell its centimetre bumps from small rocks
    spec = _terrain_cfg(name, **{"relief.rms_slope_deg": slope_deg, "rocks.abundance_k": k, "roughness": "null"})
    folder = write_terrain(instantiate(spec, name=name).build(), tmp_path / name)
    stats = measure(folder, spec)  # re-reads dtm.tif and rocks.csv
    assert stats["rms_slope_deg"] == pytest.approx(slope_deg, rel=0.2)
    model = cumulative_fractional_area(0.1, k)
    assert stats["rock_area_fraction"]["0.1"] == pytest.approx(model, rel=0.2)
    assert stats["rock_area_fraction_model"]["0.1"] == pytest.approx(model)


def test_unit_roughness_keeps_the_rms_slope_and_makes_bedrock_rougher_than_sand(tmp_path):
    from scipy import ndimage

    from marstrav.terrain.texture import BEDROCK, SAND

    product = instantiate(_terrain_cfg("plains", **{"relief.rms_slope_deg": 2.5}), name="plains").build()
    from marstrav.terrain.relief import rms_slope_deg

    # refitted with it in place (rocks, baked again on the final ground, move it by ~2 %)
    assert rms_slope_deg(product.elevation_m, 0.05, 1.0) == pytest.approx(2.5, rel=0.03)
    z = product.elevation_m.astype(float)
    residual = z - ndimage.gaussian_filter(z, 1)  # relief below ~0.05 m, the roughness scale
    inner = lambda unit: ndimage.binary_erosion(product.classes == unit, iterations=8)  # noqa: E731
    bedrock, sand = residual[inner(BEDROCK)].std(), residual[inner(SAND)].std()
    assert bedrock > 5 * sand, (bedrock, sand)  # sand keeps only the base relief


def test_rock_detection_finds_no_rocks_where_there_are_none(tmp_path):
    # rocks only between 5 and 5.01 m: none drawn in 32 x 32 m, nothing baked
    spec = _terrain_cfg(
        "plains",
        **{
            "rocks.diameter_min_m": 5.0,
            "rocks.diameter_max_m": 5.01,
            "rocks.body_diameter_min_m": 6.0,
            "roughness": "null",
        },
    )
    folder = write_terrain(instantiate(spec, name="plains").build(), tmp_path / "plains")
    product = read_terrain(folder)
    assert len(product.rocks) == 0
    from marstrav.terrain.stats import rock_area_curve, rock_mask_from_dtm

    mask = rock_mask_from_dtm(product.elevation_m, 0.05, 0.1, 0.6)
    false_area = rock_area_curve(mask, 0.05, product.rocks, [0.1])[0]
    assert false_area < 0.1 * cumulative_fractional_area(0.1, 0.07)


def test_large_rocks_are_bodies_and_small_ones_are_baked(tmp_path):
    spec = _terrain_cfg("rocky")
    product = instantiate(spec, name="rocky").build()
    assert len(product.rocks) > 0
    assert product.rocks[:, 2].min() >= spec.rocks.body_diameter_min_m
    assert product.meta["rocks_baked"] > 10 * len(product.rocks)


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    def digest(seed, tag):
        cfg = compose(["world.extent_m=16", "world.resolution_m=0.1", f"seed={seed}"])
        folder = write_terrain(instantiate(cfg.terrains.plains, name="plains").build(), tmp_path / tag)
        return {
            f: hashlib.sha256((folder / f).read_bytes()).hexdigest()
            for f in ("dtm.tif", "texture.png", "classes.png", "rocks.csv", "meta.json")
        }

    first, again, other = digest(0, "a"), digest(0, "b"), digest(1, "c")
    assert first == again
    assert first["dtm.tif"] != other["dtm.tif"]


def test_two_terrains_with_one_seed_differ():
    cfg = compose(["world.extent_m=16", "world.resolution_m=0.1"])
    a = instantiate(cfg.terrains.plains, name="plains").build()
    b = instantiate(cfg.terrains.rocky, name="rocky").build()
    assert (a.elevation_m != b.elevation_m).mean() > 0.99
