"""conf/navigate composes to its checked dataclasses; values out of range are refused."""

import dataclasses

import pytest

from marstrav.configs.navigate import LocalMapConfig, NavigateConfig, PlannerConfig
from marstrav.errors import ConfigError
from marstrav.testing.config import typed_config


def test_conf_navigate_composes_to_its_dataclasses():
    cfg = typed_config("navigate")
    assert isinstance(cfg, NavigateConfig)
    assert isinstance(cfg.local_map, LocalMapConfig) and isinstance(cfg.planner, PlannerConfig)
    assert cfg.local_map.num_cells == round(cfg.local_map.side_m / cfg.local_map.cell_size_m)


@pytest.mark.parametrize(
    "section, change, key",
    [
        ("navigate.local_map", {"side_m": 30.1}, "navigate.local_map.side_m"),  # not whole 0.2 m cells
        ("navigate.local_map", {"cell_size_m": 0.0}, "navigate.local_map.cell_size_m"),
        ("navigate.local_map", {"fusion": "max"}, "navigate.local_map.fusion"),
        ("navigate.planner", {"alpha": -1.0}, "navigate.planner.alpha"),
        ("navigate.planner", {"unknown_cost": 1.5}, "navigate.planner.unknown_cost"),
        ("navigate", {"replan_hz": 0.0}, "navigate.replan_hz"),
        ("navigate", {"goal_tolerance_m": -0.5}, "navigate.goal_tolerance_m"),
        ("navigate", {"speed_mps": 0.0}, "navigate.speed_mps"),
    ],
)
def test_a_value_out_of_range_is_a_config_error_naming_its_key(section, change, key):
    with pytest.raises(ConfigError) as caught:
        dataclasses.replace(typed_config(section), **change)
    assert caught.value.key == key


def test_a_bad_value_on_the_command_line_fails_composition():
    with pytest.raises(ConfigError, match="navigate.local_map.fusion"):
        typed_config("navigate", "navigate.local_map.fusion=max")


def test_the_large_size_drives_more_pairs_and_every_variant():
    cfg = typed_config("navigate", "navigate=large")
    default = typed_config("navigate")
    assert cfg.pairs.count_per_terrain == 12 > default.pairs.count_per_terrain
    assert cfg.sources == ["constant", "oracle", "geometric", "full", "no_color", "no_image_encoder"]
    assert cfg.replan_hz == default.replan_hz and cfg.planner == default.planner


@pytest.mark.parametrize(
    "override, key",
    [
        ("navigate.sources=[oracle]", "navigate.sources"),  # no constant: nothing to compare with
        ("navigate.sources=[constant,constant]", "navigate.sources"),
        ("navigate.pairs.max_distance_m=5.0", "navigate.pairs.max_distance_m"),  # below min_distance_m
        ("navigate.pairs.count_per_terrain=0", "navigate.pairs.count_per_terrain"),
    ],
)
def test_bad_pairs_or_sources_are_refused_naming_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        typed_config("navigate", override)
