"""The ablation variants: one architecture (`model`) and a delta per variant (`variants`).

A variant's network config is `model` with its delta merged on top, so a change to the
architecture is written once and reaches every variant (conf/variants/default.yaml).
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from marstrav.errors import InputError


def variant_names(cfg: DictConfig) -> list[str]:
    """The configured variants, in config order."""
    return list(cfg.get("variants") or {})


def variant_config(cfg: DictConfig, variant: str) -> DictConfig:
    """`model` merged with `variants.<variant>`, interpolations resolved; one line for an unknown name."""
    variants = cfg.get("variants") or {}
    if variant not in variants:
        raise InputError("config", f"variant {variant!r} is not in variants (known: {sorted(variants)})")
    # Resolved first: the merged node has no root for ${bev...} to point at.
    base = OmegaConf.to_container(cfg.model, resolve=True)
    delta = OmegaConf.to_container(variants[variant], resolve=True) or {}
    return OmegaConf.merge(base, delta)
