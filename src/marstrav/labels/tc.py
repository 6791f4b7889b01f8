"""Traversability cost (TC) per trajectory cell from IMU samples: the paper's formula.

Paper, section "Data Production": the trajectory is cut into 0.2 m x 0.2 m cells and,
for the T IMU samples whose position falls in a cell,

    TC = w1 sqrt(1/T sum_i a_mag(i)^2) + w2 theta_cum + w3 sqrt(1/(T-1) sum_i j_mag(i)^2)

with a_mag(i) = ||a_i||, j_i = Delta a_i / Delta s_i (Delta s_i regularised to at least
eps), theta_cum = sum_i ||w_i|| Delta s_i / sum_i Delta s_i. One function per term below;
`cell_costs` bins a whole sample stream and calls them, vectorised over cells.

Conventions where the paper is silent (each one a `TCConfig` field):

- Cells have their edges at integer multiples of ``cell_size_m`` in the world frame
  (gravity-aligned, x east, y north): cell (ix, iy) = (floor(x / c), floor(y / c)),
  centre ((ix + 0.5) c, (iy + 0.5) c). Only x, y bin; Delta s uses all given axes.
- Pairs: Delta a_i, Delta s_i are taken between time-consecutive kept samples i, i+1
  that lie in the same cell (default), so a cell the rover passes twice never bridges
  the gap between its visits; the paper's T-1 becomes the cell's pair count. With
  ``diff_across_cells`` every consecutive pair counts, attributed to the cell of its
  first sample. The angular term weights w_i of the pair's first sample (the paper's
  sum index).
- a_i is the specific force as recorded (gravity included, ROS ``linear_acceleration``).
  With ``include_gravity: false`` the caller passes the gravitational acceleration in
  the IMU frame per sample (see `gravity_in_imu_frame`) and a_i = f_i + g_i.
- A cell is kept only with at least one pair and ``min_samples`` samples (a single
  sample has no difference); dropped cells and their samples are counted.
- theta_cum of a cell where the rover did not move (sum Delta s = 0) is 0: its
  numerator is 0 too. (Its jerk is then Delta a / eps, as the formula says.)
- Bad samples are counted and dropped, never used: first any non-finite value in stamp,
  position, acceleration, rate or gravity; then any acceleration or rate component
  beyond what an IMU can measure (``max_abs_accel_mps2``, ``max_abs_gyro_radps``: a
  flipped bit or a corrupt message, not terrain); then every sample whose stamp is not
  later than all earlier kept stamps (out of order; duplicates included).
- ``domain: time`` is the comparison variant for the speed-invariance study: jerk
  Delta a / Delta t and the angular term as the time mean of ||w||,
  sum ||w_i|| Delta t_i / sum Delta t_i, over the same pairs.

Units: stamps s, positions m, specific force m/s^2, rates rad/s; jerk is 1/s^2 in the
spatial domain (m/s^2 per m) and m/s^3 in time. theta_cum as written is a
distance-weighted mean rate (rad/s), although the paper calls it a change per distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marstrav.configs.labels import DOMAINS, TCConfig  # noqa: F401 - TCConfig: the formula's settings


@dataclass(frozen=True)
class SampleCounts:
    """What happened to the input samples (report these; nothing is dropped silently)."""

    n_input: int
    n_nonfinite: int  # any NaN/inf in stamp, position, accel, gyro (or gravity)
    n_implausible: int  # finite, but an accel or rate component beyond the config's limits
    n_out_of_order: int  # stamp not later than every earlier kept stamp
    n_cells_dropped: int  # cells with no pair or fewer than min_samples samples
    n_samples_in_dropped_cells: int
    n_used: int  # samples in the returned cells


@dataclass(frozen=True)
class CellCosts:
    """Per-cell TC terms; all arrays have one entry per cell, sorted by (ix, iy)."""

    ix: np.ndarray  # int64, floor(x / cell_size_m)
    iy: np.ndarray  # int64
    x_m: np.ndarray  # float64 cell centre, world frame
    y_m: np.ndarray
    tc_raw: np.ndarray  # float64 w1 accel_rms + w2 angular + w3 jerk_rms
    accel_rms_mps2: np.ndarray
    angular_radps: np.ndarray  # theta_cum (spatial) or time-mean rate (time)
    jerk_rms: np.ndarray  # 1/s^2 (spatial) or m/s^3 (time)
    n_samples: np.ndarray  # int64, T
    n_pairs: np.ndarray  # int64, differences used (T-1 for a single visit)
    counts: SampleCounts
    cell_size_m: float
    domain: str

    def __len__(self) -> int:
        return len(self.tc_raw)


def _per_cell_mean(values, weights, cell, n_cells):
    """sum(weights * values) / sum(weights) per cell; NaN for a cell with no weight entries."""
    values = np.asarray(values, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    if cell is None:
        cell = np.zeros(len(values), dtype=np.int64)
        n_cells = 1
    elif n_cells is None:
        n_cells = int(cell.max()) + 1 if len(cell) else 0
    num = np.bincount(cell, weights=weights * values, minlength=n_cells)
    den = np.bincount(cell, weights=weights, minlength=n_cells)
    present = np.bincount(cell, minlength=n_cells) > 0
    out = np.full(n_cells, np.nan)
    # A cell with entries but zero total weight (the rover did not move) gets 0.
    np.divide(num, den, out=out, where=den > 0)
    out[present & (den == 0)] = 0.0
    return out


def _norm(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def acceleration_rms(accel_mps2, cell=None, n_cells=None) -> np.ndarray:
    """RMS acceleration magnitude per cell, sqrt(1/T sum_{i=1}^{T} a_mag(i)^2).

    Paper, Data Production, first term of the TC equation, with a_mag(i) = ||a_i||_2.
    accel_mps2: (n, 3) samples; cell: (n,) int cell label of each (None: one cell).
    Returns (n_cells,), NaN for a cell without samples.
    """
    a = np.asarray(accel_mps2, dtype=np.float64)
    return np.sqrt(_per_cell_mean(np.einsum("ij,ij->i", a, a), np.ones(len(a)), cell, n_cells))


def angular_change_per_distance(gyro_radps, ds_m, cell=None, n_cells=None) -> np.ndarray:
    """theta_cum = sum_{i=1}^{T-1} ||w_i||_2 Delta s_i / sum_{i=1}^{T-1} Delta s_i per cell.

    Paper, Data Production, "cumulative angular change per unit distance".
    gyro_radps: (m, 3) rate of the first sample of each pair; ds_m: (m,) ||p_{i+1} - p_i||;
    cell: (m,) cell of each pair. A cell whose pairs cover no distance gets 0 (numerator
    0 too); NaN for a cell without pairs.
    """
    return _per_cell_mean(_norm(gyro_radps), ds_m, cell, n_cells)


def spatial_jerk_rms(delta_accel_mps2, ds_m, eps_m=1e-4, cell=None, n_cells=None) -> np.ndarray:
    """RMS spatial jerk per cell, sqrt(1/(T-1) sum_{i=1}^{T-1} j_mag(i)^2).

    Paper, Data Production: j_i = Delta a_i / Delta s_i with Delta s_i regularised to at
    least eps (the paper's minimum threshold), j_mag(i) = ||j_i||_2, third TC term.
    delta_accel_mps2: (m, 3) a_{i+1} - a_i; ds_m: (m,); cell: (m,) cell of each pair.
    Returns (n_cells,) in 1/s^2, NaN for a cell without pairs.
    """
    jerk = (
        np.asarray(delta_accel_mps2, dtype=np.float64) / np.maximum(np.asarray(ds_m, dtype=np.float64), eps_m)[:, None]
    )
    j2 = np.einsum("ij,ij->i", jerk, jerk)
    return np.sqrt(_per_cell_mean(j2, np.ones(len(j2)), cell, n_cells))


def mean_angular_rate(gyro_radps, dt_s, cell=None, n_cells=None) -> np.ndarray:
    """Time-domain angular term: time mean of ||w||, sum ||w_i|| Delta t_i / sum Delta t_i.

    The time-domain counterpart of the paper's theta_cum (Data Production; the paper
    argues for the spatial form), used only for the speed-invariance comparison.
    """
    return _per_cell_mean(_norm(gyro_radps), dt_s, cell, n_cells)


def temporal_jerk_rms(delta_accel_mps2, dt_s, cell=None, n_cells=None) -> np.ndarray:
    """Time-domain jerk term: sqrt(mean ||Delta a_i / Delta t_i||^2) per cell, in m/s^3.

    The time-domain counterpart of the paper's spatial jerk (Data Production), for the
    speed-invariance comparison. dt_s must be > 0 (`cell_costs` guarantees it).
    """
    jerk = np.asarray(delta_accel_mps2, dtype=np.float64) / np.asarray(dt_s, dtype=np.float64)[:, None]
    j2 = np.einsum("ij,ij->i", jerk, jerk)
    return np.sqrt(_per_cell_mean(j2, np.ones(len(j2)), cell, n_cells))


def traversability_cost(accel_rms_mps2, angular_radps, jerk_rms, weights=(1.0, 1.0, 1.0)) -> np.ndarray:
    """TC = w1 RMS(a_mag) + w2 theta_cum + w3 RMS(j_mag) (paper, Data Production; w = 1)."""
    w1, w2, w3 = weights
    return w1 * np.asarray(accel_rms_mps2) + w2 * np.asarray(angular_radps) + w3 * np.asarray(jerk_rms)


def gravity_in_imu_frame(orientation_xyzw, gravity_world_mps2) -> np.ndarray:
    """Gravitational acceleration (pointing down) expressed in the IMU frame, (n, 3).

    orientation_xyzw: (n, 4) unit quaternions (ROS order x, y, z, w) rotating IMU-frame
    vectors into the gravity-aligned world frame. Pass the result as `gravity_imu_mps2`
    to `cell_costs` with include_gravity false: linear acceleration = specific force + g.
    """
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(np.asarray(orientation_xyzw, dtype=np.float64))
    return rot.inv().apply(np.asarray(gravity_world_mps2, dtype=np.float64))


def cell_indices(xy_m: np.ndarray, cell_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell (ix, iy) of world points: floor(x / cell_size_m), floor(y / cell_size_m)."""
    xy = np.asarray(xy_m, dtype=np.float64)
    return (np.floor(xy[:, 0] / cell_size_m).astype(np.int64), np.floor(xy[:, 1] / cell_size_m).astype(np.int64))


def _check_shapes(stamps_s, positions_m, accel_mps2, gyro_radps, gravity_imu_mps2):
    n = len(stamps_s)
    if stamps_s.ndim != 1:
        raise ValueError(f"stamps_s must be (n,), got {stamps_s.shape}")
    if positions_m.ndim != 2 or positions_m.shape[1] not in (2, 3) or len(positions_m) != n:
        raise ValueError(f"positions_m must be ({n}, 2) or ({n}, 3), got {positions_m.shape}")
    for name, arr in (("accel_mps2", accel_mps2), ("gyro_radps", gyro_radps), ("gravity_imu_mps2", gravity_imu_mps2)):
        if arr is not None and arr.shape != (n, 3):
            raise ValueError(f"{name} must be ({n}, 3), got {arr.shape}")


def _within(values: np.ndarray, limit: float | None) -> np.ndarray:
    """Rows whose every component is at most limit in magnitude (all rows for None)."""
    if limit is None:
        return np.ones(len(values), dtype=bool)
    with np.errstate(invalid="ignore"):
        return (np.abs(values) <= limit).all(axis=1)


def _valid_samples(stamps_s, arrays, accel_mps2, gyro_radps, config: TCConfig):
    """Masks: finite samples; finite and plausible; among those, strictly increasing time."""
    finite = np.isfinite(stamps_s)
    for arr in arrays:
        finite &= np.isfinite(arr).all(axis=1)
    plausible = finite & _within(accel_mps2, config.max_abs_accel_mps2) & _within(gyro_radps, config.max_abs_gyro_radps)
    t = stamps_s[plausible]
    # Running maximum of the earlier stamps: a sample must be later than all of them.
    earlier_max = np.maximum.accumulate(np.concatenate(([-np.inf], t[:-1]))) if len(t) else t
    in_order = t > earlier_max
    return finite, plausible, in_order


def _label_cells(ix, iy):
    """Cell label per sample (0..n_cells-1, ordered by (ix, iy)) and the cells' (ix, iy)."""
    if len(ix) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    # Time-ordered samples stay in a cell for many steps: group runs first, then sort
    # only the runs (far fewer than samples).
    change = np.flatnonzero((ix[1:] != ix[:-1]) | (iy[1:] != iy[:-1])) + 1
    starts = np.concatenate(([0], change))
    run_ix, run_iy = ix[starts], iy[starts]
    order = np.lexsort((run_iy, run_ix))
    sx, sy = run_ix[order], run_iy[order]
    new = np.concatenate(([True], (sx[1:] != sx[:-1]) | (sy[1:] != sy[:-1])))
    label_sorted = np.cumsum(new) - 1
    run_label = np.empty_like(label_sorted)
    run_label[order] = label_sorted
    run_len = np.diff(np.concatenate((starts, [len(ix)])))
    return np.repeat(run_label, run_len), sx[new], sy[new]


def cell_costs(
    stamps_s,
    positions_m,
    accel_mps2,
    gyro_radps,
    config: TCConfig,
    gravity_imu_mps2=None,
) -> CellCosts:
    """Bin an IMU stream into trajectory cells and compute the paper's TC per cell.

    stamps_s: (n,) sample times; positions_m: (n, 2) or (n, 3) rover position at each
    sample time in the gravity-aligned world frame (interpolated from the odometry);
    accel_mps2: (n, 3) specific force in the IMU frame; gyro_radps: (n, 3) angular rate;
    gravity_imu_mps2: (n, 3) gravity in the IMU frame, required (and only used) with
    config.include_gravity false. Samples are expected in time order; see the module
    docstring for what is dropped and counted. Returns `CellCosts`: one entry per kept
    cell, sorted by (ix, iy), with the drop counts in ``.counts``.
    """
    stamps_s = np.asarray(stamps_s, dtype=np.float64)
    positions_m = np.asarray(positions_m, dtype=np.float64)
    accel_mps2 = np.asarray(accel_mps2, dtype=np.float64)
    gyro_radps = np.asarray(gyro_radps, dtype=np.float64)
    if config.include_gravity:
        gravity_imu_mps2 = None
    elif gravity_imu_mps2 is None:
        raise ValueError("include_gravity is false: pass gravity_imu_mps2 (see gravity_in_imu_frame)")
    else:
        gravity_imu_mps2 = np.asarray(gravity_imu_mps2, dtype=np.float64)
    _check_shapes(stamps_s, positions_m, accel_mps2, gyro_radps, gravity_imu_mps2)

    arrays = [positions_m, accel_mps2, gyro_radps] + ([gravity_imu_mps2] if gravity_imu_mps2 is not None else [])
    finite, plausible, in_order = _valid_samples(stamps_s, arrays, accel_mps2, gyro_radps, config)
    keep = np.flatnonzero(plausible)[in_order]
    t, p, w = stamps_s[keep], positions_m[keep], gyro_radps[keep]
    a = accel_mps2[keep] if gravity_imu_mps2 is None else accel_mps2[keep] + gravity_imu_mps2[keep]

    ix, iy = cell_indices(p, config.cell_size_m)
    cell, cells_ix, cells_iy = _label_cells(ix, iy)
    n_cells = len(cells_ix)

    # Pairs (i, i+1) of consecutive kept samples, attributed to the cell of i.
    pair_cell = cell[:-1]
    same = cell[1:] == pair_cell
    pair = np.ones(len(pair_cell), dtype=bool) if config.diff_across_cells else same
    pair_cell = pair_cell[pair]
    delta_a = np.diff(a, axis=0)[pair]
    if config.domain == "spatial":
        step = _norm(np.diff(p, axis=0))[pair]
        angular = angular_change_per_distance(w[:-1][pair], step, pair_cell, n_cells)
        jerk = spatial_jerk_rms(delta_a, step, config.eps_m, pair_cell, n_cells)
    else:
        step = np.diff(t)[pair]
        angular = mean_angular_rate(w[:-1][pair], step, pair_cell, n_cells)
        jerk = temporal_jerk_rms(delta_a, step, pair_cell, n_cells)
    accel = acceleration_rms(a, cell, n_cells)
    tc = traversability_cost(accel, angular, jerk, config.weights)

    n_samples = np.bincount(cell, minlength=n_cells)
    n_pairs = np.bincount(pair_cell, minlength=n_cells)
    ok = (n_pairs >= 1) & (n_samples >= config.min_samples)
    counts = SampleCounts(
        n_input=len(stamps_s),
        n_nonfinite=int(len(stamps_s) - finite.sum()),
        n_implausible=int(finite.sum() - plausible.sum()),
        n_out_of_order=int(len(in_order) - in_order.sum()),
        n_cells_dropped=int(n_cells - ok.sum()),
        n_samples_in_dropped_cells=int(n_samples[~ok].sum()),
        n_used=int(n_samples[ok].sum()),
    )
    cs = config.cell_size_m
    return CellCosts(
        ix=cells_ix[ok],
        iy=cells_iy[ok],
        x_m=(cells_ix[ok] + 0.5) * cs,
        y_m=(cells_iy[ok] + 0.5) * cs,
        tc_raw=tc[ok],
        accel_rms_mps2=accel[ok],
        angular_radps=angular[ok],
        jerk_rms=jerk[ok],
        n_samples=n_samples[ok],
        n_pairs=n_pairs[ok],
        counts=counts,
        cell_size_m=cs,
        domain=config.domain,
    )
