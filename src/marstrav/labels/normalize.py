"""TC normalisation to [0, 1]: fitted on training-route cells only, reused unchanged.

The paper trains on TC in [0, 1] without saying how raw costs get there. Our default:
min-max between the 1st and 99th percentiles of the raw TC of all training-route cells,
clipped, so a few extreme cells neither stretch nor squash the scale. The fitted
`TCNormalizer` is written to JSON next to the labels and applied as is to validation
and test routes and to `marstrav label`, so every route shares one scale.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from marstrav.io.files import atomic_path


@dataclass(frozen=True)
class TCNormalizer:
    """tc = clip((tc_raw - lo) / (hi - lo), 0, 1); lo, hi in raw TC units."""

    lo: float
    hi: float
    percentiles: tuple[float, float] = (1.0, 99.0)
    n_train_cells: int | None = None  # provenance: how many cells the fit saw

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lo) and np.isfinite(self.hi) and self.hi > self.lo):
            raise ValueError(f"TC normaliser needs finite lo < hi, got lo={self.lo}, hi={self.hi}")

    @classmethod
    def fit(cls, tc_raw_train, percentiles=(1.0, 99.0)) -> TCNormalizer:
        """Percentile bounds of the training cells' raw TC (pass training routes only)."""
        values = np.asarray(tc_raw_train, dtype=np.float64).ravel()
        p_lo, p_hi = (float(p) for p in percentiles)
        if not 0.0 <= p_lo < p_hi <= 100.0:
            raise ValueError(f"normalize.percentiles must satisfy 0 <= lo < hi <= 100, got {percentiles}")
        if values.size == 0:
            raise ValueError("cannot fit the TC normaliser: no training cells")
        bad = int((~np.isfinite(values)).sum())
        if bad:
            raise ValueError(f"cannot fit the TC normaliser: {bad} non-finite training TC values")
        lo, hi = np.percentile(values, [p_lo, p_hi])
        if not hi > lo:
            raise ValueError(f"cannot fit the TC normaliser: training TC percentiles coincide ({lo})")
        return cls(lo=float(lo), hi=float(hi), percentiles=(p_lo, p_hi), n_train_cells=int(values.size))

    def apply(self, tc_raw) -> np.ndarray:
        """Normalised TC in [0, 1] (NaN stays NaN)."""
        scaled = (np.asarray(tc_raw, dtype=np.float64) - self.lo) / (self.hi - self.lo)
        return np.clip(scaled, 0.0, 1.0)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["percentiles"] = list(self.percentiles)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> TCNormalizer:
        missing = {"lo", "hi", "percentiles"} - set(d)
        if missing:
            raise ValueError(f"TC normaliser file lacks {sorted(missing)}")
        return cls(
            lo=float(d["lo"]),
            hi=float(d["hi"]),
            percentiles=tuple(float(p) for p in d["percentiles"]),
            n_train_cells=d.get("n_train_cells"),
        )

    def save(self, path: str | Path) -> None:
        """Write JSON atomically (temporary file, then rename)."""
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(self.to_dict(), indent=2) + "\n")  # field order kept, not sorted

    @classmethod
    def load(cls, path: str | Path) -> TCNormalizer:
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: cannot read the TC normaliser: {e}") from e
        return cls.from_dict(d)
