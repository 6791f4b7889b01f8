"""Which configured terrains a stage runs on: all of ``terrains``, or the one ``only`` names."""

from __future__ import annotations

from collections.abc import Mapping

from marstrav.errors import InputError


def selected_terrain_names(cfg: Mapping) -> list[str]:
    """``[only]`` when the config sets ``only`` (an InputError when no such terrain is
    configured), else every name in ``terrains``, in config order."""
    names = [str(name) for name in cfg["terrains"]]
    only = cfg.get("only")
    if only is not None:
        if only not in cfg["terrains"]:
            raise InputError(None, f"only={only}: no such terrain (have {', '.join(names)})")
        return [str(only)]
    return names
