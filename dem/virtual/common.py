"""Helpers shared by the virtual tests: building a simulation, curve analysis, crack paths."""

from __future__ import annotations

import time

import numpy as np

from ..bonds import MODE_NAMES
from ..engine import Simulation
from ..model import build_model
from ..mechanisms import family_kind, grain_factor_families
from ..params import FAMILIES, family_table, packing_method

MM = 1e-3


def make_simulation(layout, level_params: dict, resolution: str, seed: int, grain_model: str = "clump",
                    box_mm=None, radius_scale: float = 1.0, alpha: float | None = None, timestep: str | None = None,
                    inertia_scale: float = 1.0):
    model = build_model(layout, resolution, seed, grain_model, box_mm=box_mm, radius_scale=radius_scale,
                        packing=packing_method(level_params))
    kw = {"timestep": timestep, "inertia_scale": inertia_scale}
    if alpha is not None:
        kw["alpha"] = alpha
    # per-grain interface factors of a model extension (cases.mechanisms): extra boundary families
    table = grain_factor_families(model, family_table(level_params), layout)
    sim = Simulation(model, table,
                     (level_params["matrix"]["density_kg_m3"], level_params["diamond"]["density_kg_m3"]), **kw)
    return sim


def initial_slope(x: np.ndarray, y: np.ndarray, lo: float = 0.1, hi: float = 0.4) -> float | None:
    """Least-squares slope of y(x) over the pre-peak points with lo*peak <= y <= hi*peak."""
    if len(y) < 3:
        return None
    k = int(np.argmax(y))
    peak = y[k]
    sel = np.nonzero((y[: k + 1] >= lo * peak) & (y[: k + 1] <= hi * peak))[0]
    if len(sel) < 3:
        return None
    a = np.polyfit(x[sel], y[sel], 1)
    return float(a[0])


def broken_bond_table(sim) -> list[dict]:
    """Broken bonds: position in the undeformed specimen (x_mm, y_mm: the contact point of the pair
    in the reference configuration, what the crack path and the FEM compare with), position at the
    time of breaking (x_at_break_mm, y_at_break_mm), time (s), family and mode of the last failure."""
    out = []
    x0 = sim.x0
    for b in sim.broken():
        i, j = sim.bi[b], sim.bj[b]
        d = x0[j] - x0[i]
        p = x0[i] + d * (sim.r[i] / (sim.r[i] + sim.r[j]))
        out.append({"x_mm": float(p[0] / MM), "y_mm": float(p[1] / MM),
                    "x_at_break_mm": float(sim.brk_xy[b, 0] / MM), "y_at_break_mm": float(sim.brk_xy[b, 1] / MM),
                    "time_s": float(sim.brk_step[b] * sim.dt), "family": FAMILIES[int(family_kind(sim.bfam[b]))],
                    "mode": MODE_NAMES.get(int(sim.brk_mode[b]), "unknown")})
    return out


def crack_path_mm(broken: list[dict], x_window_mm: tuple[float, float], bin_mm: float, half_width_mm: float = 2.0):
    """Polyline of the main crack from broken bonds.

    The crack's x is the 0.5 mm bin with the most broken bonds inside the
    window; bonds within ``half_width_mm`` of it are binned in y (bin_mm) and
    each bin contributes its median (x, y). Points ordered by y."""
    if not broken:
        return []
    xy = np.array([[b["x_mm"], b["y_mm"]] for b in broken])
    sel = (xy[:, 0] >= x_window_mm[0]) & (xy[:, 0] <= x_window_mm[1])
    xy = xy[sel]
    if len(xy) == 0:
        return []
    edges = np.arange(x_window_mm[0], x_window_mm[1] + 0.5, 0.5)
    hist, _ = np.histogram(xy[:, 0], edges)
    x0 = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
    xy = xy[np.abs(xy[:, 0] - x0) <= half_width_mm]
    ybin = np.floor(xy[:, 1] / bin_mm).astype(int)
    pts = []
    for k in np.unique(ybin):
        s = xy[ybin == k]
        pts.append([float(np.median(s[:, 0])), float(np.median(s[:, 1]))])
    pts.sort(key=lambda p: p[1])
    return pts


def debonded_grains(sim, fraction: float = 0.5) -> list[int]:
    """Grains (layout indices) whose broken boundary bonds are at least ``fraction`` of their boundary bonds."""
    grain = sim.model.grain
    bnd = np.nonzero(family_kind(sim.bfam) == 2)[0]
    if len(bnd) == 0:
        return []
    gi = np.where(grain[sim.bi[bnd]] >= 0, grain[sim.bi[bnd]], grain[sim.bj[bnd]])
    broken = sim.brk_step[bnd] >= 0
    out = []
    for g in np.unique(gi):
        sel = gi == g
        if broken[sel].mean() >= fraction:
            out.append(int(g))
    return out


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.wall_s = time.perf_counter() - self.t0
