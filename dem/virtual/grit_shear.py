"""Single-grit shear (the paper's Sec. 2.3, Fig. 1 and 6): critical force of an exposed grain.

A grain exposed H above the bond level (the block's top face) is pushed
sideways at ``velocity_m_s`` (the lab's 0.5 mm/s is far too slow for
explicit dynamics) by a rigid, frictionless, flat-faced tool: a vertical
half-plane (normal +x) that acts only on the grain's discs whose centre lies
in the band LH +- ``tool_half_height_mm`` above the bond level (LH =
``lh_um``, 100 um in the paper), i.e. a blade face 2 x 50 um high centred
LH above the bond (the discs in the band at the start; the set is kept
while the grain moves). Contact law: the linear wall contact k_w = 2 E_c t
(dem.engine, the rigid-wall limit of the disc "connector" k = E A / L with
A = 2 r t, L = r). The block's bottom and side discs (within one mean
diameter of those faces) are held fixed.

Why a flat face and not a small cylinder: the earlier tool, a disc of radius
50 um centred LH above the bond, met the grain's boundary discs (radius
~45 um at coarse) at a contact normal inclined by whatever the packing put
there; a frictionless contact inclined by phi pushes the grain down (or
lifts it) with F_x tan(phi), which set the critical force more than the
bonds did (the same grain at H = 230 um: 36 to 142 N between packings,
contact points 19 to 46 um below the tool axis). The flat face
pushes horizontally whatever disc it meets, like the lab's blade.

Critical force: the force at the first drop (interfacial debonding), not the
maximum. Two events mark the onset of debonding; the first of them to happen
ends the search, and the critical force is the running maximum of the force
up to it (``critical_by`` says which fired):

* ``drop``: the force stays more than ``drop`` (5 %) below its running
  maximum for ``confirm`` consecutive records (2 x ``record_every`` steps;
  each record is already the mean over its chunk of steps), after at least
  one boundary bond has lost its contact or parallel bond. A one-record dip
  does not count.
* ``cluster``: a fraction ``cluster_fraction`` (25 %) of the grain's boundary
  bonds has broken. Without it, a grain locked mechanically by the matrix
  (its widest section below the bond level) debonds bond by bond while the
  force keeps rising on the contacts, and the first drop came only when the
  tool had ploughed the grain out: 604 N at 50 deg with the earlier exposure
  definition (all 11 boundary bonds broken before it, 0.28 mm of tool
  travel), against 71 N at 0 deg.

3D force = line force (N/mm) x ``specimen.thickness_mm`` (the grain width,
cases.generators.grit).

The lab and the paper calibrate on one grain; a 2D hexagon's response
depends on its orientation, so the calibration uses the mean over
``cases.catalogue.grit_orientation_set`` (:func:`dem.calibrate.orientation_mean`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checkpoint import restorable, resume, tick
from .common import MM, broken_bond_table


# discs of half the level's mean radius: a 550 um grain then holds about 30 discs (coarse)
GRIT_RADIUS_SCALE = 0.5


@restorable("grit_shear.FirstDrop")
class FirstDrop:
    """The critical-force rule of the module docstring, fed one record at a time.

    ``update(force, damaged, n_broken)``: force of this record, whether any boundary bond has lost its
    contact or parallel bond, how many boundary bonds have broken. After it returns True,
    ``critical`` holds the critical force and ``by`` the event ("drop" or "cluster")."""

    def __init__(self, n_boundary: int, drop: float = 0.05, confirm: int = 2, cluster_fraction: float = 0.25):
        self.n = max(int(n_boundary), 1)
        self.drop, self.confirm, self.cluster_fraction = drop, confirm, cluster_fraction
        self.running = 0.0
        self.below = 0
        self.critical = None
        self.by = None

    def update(self, force: float, damaged: bool, n_broken: int) -> bool:
        if self.critical is not None:
            return True
        self.below = self.below + 1 if (force < (1 - self.drop) * self.running and damaged) else 0
        if self.below >= self.confirm:
            self.critical, self.by = self.running, "drop"
        elif n_broken >= self.cluster_fraction * self.n:
            self.critical, self.by = max(self.running, force), "cluster"
        self.running = max(self.running, force)
        return self.critical is not None


@dataclass
class GritShearProtocol:
    lh_um: float = 100.0
    tool_half_height_mm: float = 0.05
    velocity_m_s: float = 0.5
    ramp_s: float = 2e-5
    drop: float = 0.05
    confirm: int = 2
    cluster_fraction: float = 0.25
    stop_fraction: float = 0.5
    max_travel_mm: float = 0.3
    record_every: int = 50

    def __post_init__(self):
        checks = {"lh_um": self.lh_um > 0, "tool_half_height_mm": self.tool_half_height_mm > 0,
                  "velocity_m_s": self.velocity_m_s > 0, "ramp_s": self.ramp_s >= 0, "drop": 0 < self.drop < 1,
                  "confirm": isinstance(self.confirm, int) and self.confirm >= 1,
                  "cluster_fraction": 0 < self.cluster_fraction <= 1, "stop_fraction": 0 < self.stop_fraction < 1,
                  "max_travel_mm": self.max_travel_mm > 0,
                  "record_every": isinstance(self.record_every, int) and self.record_every >= 1}
        allowed = {"lh_um": "> 0", "tool_half_height_mm": "> 0", "velocity_m_s": "> 0", "ramp_s": ">= 0",
                   "drop": "0 < drop < 1", "confirm": "an integer >= 1", "cluster_fraction": "0 < f <= 1",
                   "stop_fraction": "0 < f < 1", "max_travel_mm": "> 0", "record_every": "an integer >= 1"}
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"GritShearProtocol.{name} = {getattr(self, name)!r}: allowed {allowed[name]}")


def run_grit_shear(sim, layout, protocol: GritShearProtocol | None = None, progress: bool = True, frame=None,
                   checkpoint=None) -> dict:
    """Drive the grit-shear test on ``sim``; ``checkpoint`` as in :func:`dem.virtual.bend.run_bend`."""
    p = protocol or GritShearProtocol()
    spec = layout.specimen
    rm = sim.model.mean_radius
    x0 = sim.x0
    hold = (x0[:, 1] < 2 * rm) | (x0[:, 0] < 2 * rm) | (x0[:, 0] > sim.model.width - 2 * rm)
    sim.fix_particles(hold & (sim.model.grain < 0))
    y_tool = spec.height_mm * MM + p.lh_um * 1e-6
    hh = p.tool_half_height_mm * MM
    members = np.nonzero(sim.model.grain == 0)[0]
    if len(members) == 0:
        raise ValueError("grit shear: the layout's grain got no discs at this resolution")
    near = members[np.abs(x0[members, 1] - y_tool) <= hh]
    if len(near) == 0:
        raise ValueError(f"grit shear: no disc of the grain has its centre within {p.tool_half_height_mm} mm of "
                         f"the loading height LH = {p.lh_um} um above the bond level at this resolution")
    x_start = float(np.min(x0[near, 0] - sim.r[near])) - 0.2 * rm
    k = sim.add_plane_wall("tool", (x_start, y_tool), (1.0, 0.0))
    # the tool is an infinite half-plane: only the blade's discs may meet it (else it would push the block
    # too). The set is fixed at the start: a disc switched into the list while already overlapping the face
    # would get its whole overlap force at once and create energy (measured: DemInstabilityError).
    sim.restrict_wall(k, near)
    bnd = np.nonzero(sim.bfam >= 2)[0]  # boundary bonds, per-grain families too (dem.mechanisms)
    cb0 = sim.cb_ok[bnd].copy()
    travel, force = [0.0], [0.0]
    peak = 0.0
    rule = FirstDrop(len(bnd), p.drop, p.confirm, p.cluster_fraction)
    t = 0.0
    frame_every = max(1, int(p.max_travel_mm * MM / p.velocity_m_s / sim.dt / 40))
    next_frame = 0
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=p.max_travel_mm, desc="dem grit shear", unit="mm", leave=False)
    saved = resume(checkpoint, sim, frame, ("travel", "force", "peak", "rule", "t", "next_frame"))
    if saved is not None:
        travel, force, peak, rule, t, next_frame = saved
    while True:
        vel = p.velocity_m_s * min(1.0, (t + 0.5 * p.record_every * sim.dt) / p.ramp_s)
        sim.set_wall_velocity(k, (vel, 0.0))
        sim.run_steps(p.record_every)
        t = sim.step * sim.dt
        d = sim.wgeo[k, 0] - x_start
        fx = -sim.wall_force(k)[0]
        travel.append(d)
        force.append(fx)
        if frame is not None and sim.step >= next_frame:
            frame(sim, t)
            next_frame = sim.step + frame_every
        if bar is not None:
            bar.n = round(d / MM, 4)
            bar.refresh()
        peak = max(peak, fx)
        if rule.critical is None:
            lost = bool(np.any((sim.pb_ok[bnd] == 0) | (sim.cb_ok[bnd] < cb0)))
            rule.update(fx, lost, int(np.count_nonzero(sim.brk_step[bnd] >= 0)))
        critical = rule.critical
        if (critical is not None and fx < p.stop_fraction * peak) or d >= p.max_travel_mm * MM:
            break
        tick(checkpoint, sim, frame, travel=travel, force=force, peak=peak, rule=rule, t=t, next_frame=next_frame)
    if bar is not None:
        bar.close()
    f3d = np.array(force) * MM * spec.thickness_mm
    scale = MM * spec.thickness_mm
    return {
        "deflection_mm": (np.array(travel) / MM).tolist(), "force_n": f3d.tolist(),
        "critical_force_n": None if critical is None else float(critical * scale), "critical_by": rule.by,
        "peak_force_n": float(f3d.max()), "broken_bonds": broken_bond_table(sim),
        "n_boundary_bonds": int(len(bnd)), "n_boundary_broken": int(np.sum(sim.brk_step[bnd] >= 0)),
        "protocol": p.__dict__.copy(),
    }
