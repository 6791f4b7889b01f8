"""PointPillars point encoder: pillars on the BEV grid -> PointNet -> BEV pseudo-image.

Paper, "Point Cloud Encoding": V = PointPillars(P), V in R^{H' x W' x C} (Lang et al. 2019).

Grid convention (shared with the labels): cell (i, j) covers
x in [x_min_m + i * cell_size_m, x_min_m + (i + 1) * cell_size_m) and
y in [y_min_m + j * cell_size_m, ...), in ``base_link`` (x forward, y left, z up).
Row i runs along x (forward), column j along y (left); pseudo-images and costmaps
are indexed [..., i, j].

Everything is vectorised: points are never padded into a dense (pillars, points)
tensor. The PointNet runs on the flat list of kept points and the max over a pillar is
a ``scatter_reduce(amax)``, so padded points (``point_valid`` False) never take part.

Point features (D = 11, or 8 without colour): x, y, z [m]; r, g, b; offsets to the mean
of the pillar's kept points (3); offsets to the pillar centre in x, y (2; PointPillars'
x_p, y_p: a pillar has no z centre). Points outside the grid's x/y/z box, or with
non-finite coordinates, are dropped.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from marstrav.bev_grid import BevGrid


class Pillars(NamedTuple):
    """Non-empty pillars of a batch, one row each."""

    features: torch.Tensor  # (P, C) float
    flat_cell_index: torch.Tensor  # (P,) long: b * H'W' + i * W' + j


class PillarPoints(NamedTuple):
    """Kept points with their augmented features, and the pillars they fall in."""

    features: torch.Tensor  # (K, D) augmented point features
    pillar_of_point: torch.Tensor  # (K,) long: row of the point's pillar
    flat_cell_index: torch.Tensor  # (P,) long: b * H'W' + i * W' + j of each pillar


def point_feature_channels(use_color: bool) -> int:
    """Augmented point feature size: xyz, rgb?, offset to pillar mean (3), to centre (2)."""
    return 3 + (3 if use_color else 0) + 3 + 2


class PillarFeatureNet(nn.Module):
    """Groups points into pillars, augments them, PointNet (Linear-BN-ReLU) + max.

    Points beyond ``max_points_per_pillar`` in a pillar are dropped, keeping the first
    ones in input order. Pillars beyond ``max_pillars`` in a frame are dropped, the
    least populated first (ties: the higher cell index first), so the choice is
    deterministic and sheds sparse clutter before dense ground.
    """

    def __init__(
        self,
        grid: BevGrid,
        use_color: bool = True,
        out_channels: int = 64,
        max_points_per_pillar: int = 32,
        max_pillars: int = 12000,
    ) -> None:
        super().__init__()
        if max_points_per_pillar < 1 or max_pillars < 1:
            raise ValueError("max_points_per_pillar and max_pillars must be >= 1")
        self.grid = grid
        self.use_color = use_color
        self.max_points_per_pillar = max_points_per_pillar
        self.max_pillars = max_pillars
        self.in_channels = point_feature_channels(use_color)
        self.out_channels = out_channels
        # Point features mix metres (x, y span +-10 m) with colours in [0, 1] whose
        # contrast between terrain units is a few hundredths: standardising each input
        # channel lets the PointNet see colour at all (unscaled, the pillar path learned
        # nothing from it; README, deviations).
        self.input_norm = nn.BatchNorm1d(self.in_channels)
        # Bias is redundant in front of batch norm (as in PointPillars).
        self.linear = nn.Linear(self.in_channels, out_channels, bias=False)
        self.norm = nn.BatchNorm1d(out_channels)

    def forward(self, points: torch.Tensor, point_valid: torch.Tensor) -> Pillars:
        """points (B, N, 6): x, y, z [m], r, g, b [0, 1]; point_valid (B, N) bool."""
        grouped = self.point_features(points, point_valid)
        standardised = _batch_norm(self.input_norm, grouped.features, self.training)
        per_point = F.relu(_batch_norm(self.norm, self.linear(standardised), self.training))
        pillar_features = pillar_max(per_point, grouped.pillar_of_point, len(grouped.flat_cell_index))
        return Pillars(pillar_features, grouped.flat_cell_index)

    def point_features(self, points: torch.Tensor, point_valid: torch.Tensor) -> PillarPoints:
        """Groups the valid, in-grid points into pillars and augments them."""
        batch_size = points.shape[0]
        cell_i, cell_j, in_grid = self._cells_of(points)
        keep = point_valid & in_grid
        frame = torch.arange(batch_size, device=points.device).unsqueeze(1)
        flat_cell = frame * self._cells_per_frame + cell_i * self.grid.num_cells_y + cell_j

        flat_cell, cell_i, cell_j, kept = flat_cell[keep], cell_i[keep], cell_j[keep], points[keep]
        point_keep, pillar_of_point, pillar_cells = self._select(flat_cell, batch_size)
        kept, cell_i, cell_j = kept[point_keep], cell_i[point_keep], cell_j[point_keep]
        features = self._augment(kept, cell_i, cell_j, pillar_of_point, len(pillar_cells))
        return PillarPoints(features, pillar_of_point, pillar_cells)

    @property
    def _cells_per_frame(self) -> int:
        return self.grid.num_cells_x * self.grid.num_cells_y

    def _cells_of(self, points: torch.Tensor):
        """Cell (i, j) of every point and whether it lies inside the grid's box."""
        g = self.grid
        xyz = torch.nan_to_num(points[..., :3], nan=math.inf)  # NaN points fall outside
        x, y, z = xyz.unbind(dim=-1)
        in_grid = (
            (x >= g.x_min_m) & (x < g.x_max_m) & (y >= g.y_min_m) & (y < g.y_max_m) & (z >= g.z_min_m) & (z < g.z_max_m)
        )
        # Zero outside points before the cast to long (infinities do not cast);
        # clamp guards float rounding at the upper edge.
        x = torch.where(in_grid, x, g.x_min_m)
        y = torch.where(in_grid, y, g.y_min_m)
        cell_i, cell_j = g.cell_index(x, y)
        cell_i, cell_j = cell_i.clamp(0, g.num_cells_x - 1), cell_j.clamp(0, g.num_cells_y - 1)
        return cell_i, cell_j, in_grid

    def _select(self, flat_cell: torch.Tensor, batch_size: int):
        """Caps points per pillar and pillars per frame.

        Returns (point_keep mask over the given points, pillar index of each kept point,
        flat cell index of each kept pillar).
        """
        cells, pillar_of_point, counts = torch.unique(flat_cell, sorted=True, return_inverse=True, return_counts=True)
        # Rank of each point inside its pillar, in input order (stable sort).
        order = torch.argsort(pillar_of_point, stable=True)
        starts = torch.cumsum(counts, 0) - counts
        rank_sorted = torch.arange(len(order), device=flat_cell.device) - torch.repeat_interleave(starts, counts)
        rank = torch.empty_like(rank_sorted)
        rank[order] = rank_sorted
        point_keep = rank < self.max_points_per_pillar

        pillar_keep = self._pillar_keep(cells, counts.clamp(max=self.max_points_per_pillar), batch_size)
        point_keep &= pillar_keep[pillar_of_point]
        compact_index = torch.cumsum(pillar_keep.long(), 0) - 1
        return point_keep, compact_index[pillar_of_point[point_keep]], cells[pillar_keep]

    def _pillar_keep(self, cells: torch.Tensor, counts: torch.Tensor, batch_size: int) -> torch.Tensor:
        frame = cells // self._cells_per_frame
        # cells are sorted ascending: a stable sort on -count keeps ties by cell index,
        # a second stable sort on frame groups the frames.
        by_count = torch.argsort(-counts, stable=True)
        order = by_count[torch.argsort(frame[by_count], stable=True)]
        per_frame = torch.bincount(frame, minlength=batch_size)
        frame_start = torch.cumsum(per_frame, 0) - per_frame
        rank_sorted = torch.arange(len(order), device=cells.device) - frame_start[frame[order]]
        keep = torch.zeros_like(cells, dtype=torch.bool)
        keep[order] = rank_sorted < self.max_pillars
        return keep

    def _augment(self, points, cell_i, cell_j, pillar_of_point, num_pillars):
        """x, y, z, (r, g, b), offsets to the pillar's point mean and to its centre."""
        g = self.grid
        xyz = points[:, :3]
        sums = xyz.new_zeros(num_pillars, 3).index_add_(0, pillar_of_point, xyz)
        counts = torch.bincount(pillar_of_point, minlength=num_pillars).clamp(min=1)
        mean = sums / counts.unsqueeze(1).to(xyz.dtype)
        to_mean = xyz - mean[pillar_of_point]
        centre_x = g.x_min_m + (cell_i.to(xyz.dtype) + 0.5) * g.cell_size_m
        centre_y = g.y_min_m + (cell_j.to(xyz.dtype) + 0.5) * g.cell_size_m
        to_centre = torch.stack((xyz[:, 0] - centre_x, xyz[:, 1] - centre_y), dim=1)
        parts = [xyz, points[:, 3:6]] if self.use_color else [xyz]
        return torch.cat(parts + [to_mean, to_centre], dim=1)


def _batch_norm(norm: nn.BatchNorm1d, h: torch.Tensor, training: bool) -> torch.Tensor:
    # Batch statistics need two rows; an (almost) empty batch uses the running stats.
    if training and h.shape[0] < 2:
        n = norm
        return F.batch_norm(h, n.running_mean, n.running_var, n.weight, n.bias, False, 0.0, n.eps)
    return norm(h)


def pillar_max(values: torch.Tensor, pillar_of_point: torch.Tensor, num_pillars: int) -> torch.Tensor:
    """Channel-wise max of point rows (K, C) over their pillars -> (num_pillars, C).

    Every pillar must hold a point. Same values and gradients as
    ``new_zeros(P, C).scatter_reduce(0, index, values, "amax", include_self=False)``,
    whose generic backward (it also differentiates the zero `self` it then ignores)
    took ~1.5x as long here: 120k points x 64 channels, ~290 vs ~200 ms on 2 cores.
    """
    return _PillarMax.apply(values, pillar_of_point.unsqueeze(1).expand_as(values), num_pillars)


class _PillarMax(torch.autograd.Function):
    @staticmethod
    def forward(ctx, values: torch.Tensor, index: torch.Tensor, num_pillars: int) -> torch.Tensor:
        peak = values.new_zeros(num_pillars, values.shape[1]).scatter_reduce(
            0, index, values, reduce="amax", include_self=False
        )
        ctx.save_for_backward(values, index, peak)
        return peak

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        values, index, peak = ctx.saved_tensors
        # As torch's amax backward: points tied at the max share the pillar's gradient.
        at_peak = values == peak.gather(0, index)
        ties = torch.zeros_like(peak).scatter_add_(0, index, at_peak.to(peak.dtype))
        shared = (grad / ties).gather(0, index)
        return torch.where(at_peak, shared, torch.zeros_like(shared)), None, None


class PillarScatter(nn.Module):
    """Scatters pillar features to the dense BEV pseudo-image (B, C, H', W')."""

    def __init__(self, grid: BevGrid, in_channels: int) -> None:
        super().__init__()
        self.grid = grid
        self.out_channels = in_channels

    def forward(self, pillars: Pillars, batch_size: int) -> torch.Tensor:
        height, width = self.grid.shape
        canvas = pillars.features.new_zeros(batch_size * height * width, self.out_channels)
        canvas = canvas.index_copy(0, pillars.flat_cell_index, pillars.features)
        return canvas.view(batch_size, height, width, self.out_channels).permute(0, 3, 1, 2).contiguous()
