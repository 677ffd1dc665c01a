"""Single-grit shear (the paper's Sec. 2.3, Fig. 1 and 6): critical force of an exposed grain.

A grain exposed H above the bond level (the block's top face) is pushed
sideways by a rigid tool (a disc of radius ``tool_radius_mm``) whose centre
is LH = ``lh_um`` (100 um in the paper) above the bond level, moving at
``velocity_m_s`` (the lab's 0.5 mm/s is far too slow for explicit dynamics;
we check the rate independence instead). The block's bottom and side discs
(within one mean diameter of those faces) are held fixed.

Critical force: the force at the first drop (interfacial debonding), not the
maximum: the running maximum at the first moment the force falls more than
``drop`` (5 %) below it after a boundary bond has lost its contact bond or
its parallel bond. 3D force = line
force (N/mm) x ``specimen.thickness_mm`` (the grain width, cases.generators.grit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .common import MM, broken_bond_table


# discs of half the level's mean radius: a 550 um grain then holds about 30 discs (coarse)
GRIT_RADIUS_SCALE = 0.5


@dataclass
class GritShearProtocol:
    lh_um: float = 100.0
    tool_radius_mm: float = 0.05
    velocity_m_s: float = 0.5
    ramp_s: float = 2e-5
    drop: float = 0.05
    stop_fraction: float = 0.5
    max_travel_mm: float = 0.3
    record_every: int = 50


def run_grit_shear(sim, layout, protocol: GritShearProtocol | None = None, progress: bool = True, frame=None) -> dict:
    p = protocol or GritShearProtocol()
    spec = layout.specimen
    rm = sim.model.mean_radius
    x0 = sim.x0
    hold = (x0[:, 1] < 2 * rm) | (x0[:, 0] < 2 * rm) | (x0[:, 0] > sim.model.width - 2 * rm)
    sim.fix_particles(hold & (sim.model.grain < 0))
    y_tool = spec.height_mm * MM + p.lh_um * 1e-6
    rt = p.tool_radius_mm * MM
    members = np.nonzero(sim.model.grain == 0)[0]
    if len(members) == 0:
        raise ValueError("grit shear: the layout's grain got no discs at this resolution")
    near = members[np.abs(x0[members, 1] - y_tool) < rt + sim.r[members]]
    x_start = float(np.min(x0[near, 0] - sim.r[near])) - rt - 0.2 * rm
    k = sim.add_circle_wall("tool", (x_start, y_tool), rt)
    bnd = np.nonzero(sim.bfam == 2)[0]
    cb0 = sim.cb_ok[bnd].copy()
    travel, force = [0.0], [0.0]
    running, critical, peak = 0.0, None, 0.0
    t = 0.0
    frame_every = max(1, int(p.max_travel_mm * MM / p.velocity_m_s / sim.dt / 40))
    next_frame = 0
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=p.max_travel_mm, desc="dem grit shear", unit="mm", leave=False)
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
        running = max(running, fx)
        peak = max(peak, fx)
        damaged = np.any((sim.pb_ok[bnd] == 0) | (sim.cb_ok[bnd] < cb0))
        if critical is None and fx < (1 - p.drop) * running and damaged:
            critical = running
        if (critical is not None and fx < p.stop_fraction * peak) or d >= p.max_travel_mm * MM:
            break
    if bar is not None:
        bar.close()
    f3d = np.array(force) * MM * spec.thickness_mm
    scale = MM * spec.thickness_mm
    return {
        "deflection_mm": (np.array(travel) / MM).tolist(), "force_n": f3d.tolist(),
        "critical_force_n": None if critical is None else float(critical * scale),
        "peak_force_n": float(f3d.max()), "broken_bonds": broken_bond_table(sim),
        "n_boundary_bonds": int(len(bnd)), "n_boundary_broken": int(np.sum(sim.brk_step[bnd] >= 0)),
        "protocol": p.__dict__.copy(),
    }
