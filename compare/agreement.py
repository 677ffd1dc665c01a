"""Agreement measures between two result records (DEM against FEM, or either
against a repeat) and D_TRS trends over a series.

- Stiffness: relative difference, only on the same deflection definition.
- Crack path: distance between two polylines in mm, both ways: the mean
  distance of points sampled along one path to the other (symmetrised) and
  the Hausdorff distance (the worst point).
- Debonded grains: Jaccard index |A & B| / |A | B| of the grain sets.
- D_TRS = (sigma0 - sigma) / sigma0 * 100 % per case; over a series its
  slope against L_total (least squares with standard error: ``trend`` over
  case values, ``dtrs_slope_per_mm`` over a series' independent values) and
  the rank agreement of two solvers, or of a solver and the paper (Spearman
  rho, Kendall tau).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from cases import ResultError, ResultRecord


def relative_difference(a: float, b: float) -> float:
    """(a - b) / b."""
    return (a - b) / b


def stiffness_difference(a: ResultRecord, b: ResultRecord) -> float:
    """Relative stiffness difference (a - b) / b; both on the same deflection definition."""
    if a.stiffness_n_per_mm is None or b.stiffness_n_per_mm is None:
        raise ResultError("stiffness_difference: both records need stiffness_n_per_mm")
    if a.stiffness_definition != b.stiffness_definition:
        raise ResultError(
            f"stiffness_difference: definitions differ ({a.stiffness_definition!r} vs "
            f"{b.stiffness_definition!r}); compare stiffness only on the same deflection definition")
    return relative_difference(a.stiffness_n_per_mm, b.stiffness_n_per_mm)


def _resample(path: np.ndarray, step_mm: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    if s[-1] == 0.0:
        return path[:1]
    t = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / step_mm)) + 1))
    return np.column_stack((np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])))


def _point_to_polyline(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.einsum("pkd,kd->pk", points[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)


@dataclass(frozen=True)
class PathDistance:
    mean_mm: float       # symmetrised mean distance of one path's points to the other path
    hausdorff_mm: float  # largest such distance, both ways


def path_distance(a, b, step_mm: float = 0.02) -> PathDistance:
    """Distance between two crack paths given as [[x_mm, y_mm], ...] polylines."""
    pa, pb = np.asarray(a, dtype=float).reshape(-1, 2), np.asarray(b, dtype=float).reshape(-1, 2)
    if len(pa) == 0 or len(pb) == 0:
        raise ResultError("path_distance: both crack paths need at least one point")
    sa, sb = _resample(pa, step_mm), _resample(pb, step_mm)
    dab, dba = _point_to_polyline(sa, pb), _point_to_polyline(sb, pa)
    return PathDistance(0.5 * (dab.mean() + dba.mean()), max(dab.max(), dba.max()))


def debond_jaccard(a, b) -> float:
    """|A & B| / |A | B| of two sets of debonded grain indices; 1.0 when both are empty."""
    sa, sb = set(a), set(b)
    if not sa and not sb:
        return 1.0
    return len(sa & sb) / len(sa | sb)


def d_trs_pct(trs_mpa, sigma0_mpa: float):
    """Percent reduction of TRS against the matrix alone."""
    return (sigma0_mpa - np.asarray(trs_mpa, dtype=float)) / sigma0_mpa * 100.0


@dataclass(frozen=True)
class Trend:
    slope: float          # d D_TRS / d L_total, % per mm
    slope_stderr: float
    intercept: float
    r: float


def trend(l_total_mm, d_trs) -> Trend:
    """Least-squares line of D_TRS against L_total over a series (at least 3 cases)."""
    x, y = np.asarray(l_total_mm, float), np.asarray(d_trs, float)
    if len(x) < 3:
        raise ResultError(f"trend: {len(x)} cases; a slope with an error needs at least 3")
    fit = stats.linregress(x, y)
    return Trend(fit.slope, fit.stderr, fit.intercept, fit.rvalue)


def rank_agreement(a, b) -> float:
    """Spearman rank correlation of two solvers' values over the same cases."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) != len(b) or len(a) < 3:
        raise ResultError(f"rank_agreement: needs two equal series of at least 3 values (got {len(a)}, {len(b)})")
    return float(stats.spearmanr(a, b).statistic)


@dataclass(frozen=True)
class SeriesSlope:
    slope_per_mm: float   # d D_TRS / d L_total, % per mm
    stderr: float
    n: int                # independent values fitted (a layout's mean or a packing each)


def dtrs_slope_per_mm(l_total_mm, d_trs) -> SeriesSlope | None:
    """Slope of D_TRS against L_total over a series' independent values, with its standard error; None when
    fewer than three values or L_total does not vary (the mix, distribution and rows series hold it fixed)."""
    x, y = np.asarray(l_total_mm, float), np.asarray(d_trs, float)
    if len(x) < 3 or np.ptp(x) == 0:
        return None
    fit = stats.linregress(x, y)
    return SeriesSlope(float(fit.slope), float(fit.stderr), int(len(x)))


@dataclass(frozen=True)
class RankAgreement:
    tau: float       # Kendall tau-b
    p_value: float   # two-sided, exact for small n without ties (scipy.stats.kendalltau)
    n: int


def kendall_tau(a, b) -> RankAgreement | None:
    """Kendall rank correlation of two sets of values over the same cases; None with fewer than 3 pairs or
    when either side has no spread (tau is undefined)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) != len(b):
        raise ResultError(f"kendall_tau: two equal series needed (got {len(a)}, {len(b)})")
    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    res = stats.kendalltau(a, b)
    return RankAgreement(float(res.statistic), float(res.pvalue), int(len(a)))
