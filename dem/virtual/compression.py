"""Uniaxial compression between rigid frictionless platens: UCS, E and nu of the matrix.

A square box of the matrix (side ``side_mm``, default 6 mm like the lab cube)
between a fixed bottom platen (y = 0) and a top platen driven down at
``velocity_m_s`` after a ramp. Stress = platen line force / width (Pa, t = 1 m),
axial strain = platen travel / height. E = slope of stress against strain
between 10 % and 40 % of the peak (:func:`dem.virtual.common.initial_slope`);
nu = (lateral expansion) / (axial shortening) at 40 % of the peak, the lateral strain from
the mean x of the discs within one diameter of each side face. UCS = peak stress.
Platens are frictionless (the lab platens are not: end friction raises a
measured UCS; we do not model it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checkpoint import resume, tick
from .common import MM, broken_bond_table, initial_slope


@dataclass
class CompressionProtocol:
    side_mm: float = 6.0
    velocity_m_s: float = 0.5
    ramp_s: float = 5e-5
    drop_fraction: float = 0.7
    max_strain: float = 0.3
    record_every: int = 100


def run_compression(sim, protocol: CompressionProtocol | None = None, progress: bool = True, frame=None,
                    checkpoint=None) -> dict:
    """Drive the compression test on ``sim``; ``checkpoint`` as in :func:`dem.virtual.bend.run_bend`."""
    p = protocol or CompressionProtocol()
    width, height = sim.model.width, sim.model.height
    # the platens are frictionless: once a shear band has formed, a wedge may slide out sideways by
    # about the platen travel while the stress stays above drop_fraction x peak (seen at tau_pb / sigma_pb
    # 0.21: a block bonded to most of the box 2.85 mm out of a 6 mm box). That is not a blow-up, so
    # the escape box of the instability check gets one more box width on each side.
    sim.box_lo[0] -= width
    sim.box_hi[0] += width
    sim.add_plane_wall("bottom", (0.0, 0.0), (0.0, 1.0))
    k_top = sim.add_plane_wall("top", (0.0, height), (0.0, -1.0))
    rm = sim.model.mean_radius
    left = np.nonzero(sim.x0[:, 0] < 2 * rm)[0]
    right = np.nonzero(sim.x0[:, 0] > width - 2 * rm)[0]
    strain, stress, lateral = [0.0], [0.0], [0.0]
    peak = 0.0
    failed = False
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=p.max_strain, desc="dem compression", leave=False)
    t = 0.0
    y0 = sim.wgeo[k_top, 1]
    frame_every = max(1, int(p.max_strain * height / p.velocity_m_s / sim.dt / 40))
    next_frame = 0
    saved = resume(checkpoint, sim, frame, ("strain", "stress", "lateral", "peak", "t", "next_frame"))
    if saved is not None:
        strain, stress, lateral, peak, t, next_frame = saved
    while True:
        vel = p.velocity_m_s * min(1.0, (t + 0.5 * p.record_every * sim.dt) / p.ramp_s)
        sim.set_wall_velocity(k_top, (0.0, -vel))
        sim.run_steps(p.record_every)
        t = sim.step * sim.dt
        e_ax = (y0 - sim.wgeo[k_top, 1]) / height
        s_ax = sim.wall_force(k_top)[1] / width                 # reaction pushes the top platen up: > 0
        wnow = np.mean(sim.x[right, 0]) - np.mean(sim.x[left, 0])
        w0 = np.mean(sim.x0[right, 0]) - np.mean(sim.x0[left, 0])
        strain.append(e_ax)
        stress.append(s_ax)
        lateral.append((wnow - w0) / w0)
        if frame is not None and sim.step >= next_frame:
            frame(sim, t)
            next_frame = sim.step + frame_every
        if bar is not None:
            bar.n = round(e_ax, 4)
            bar.refresh()
        if s_ax > peak:
            peak = s_ax
        elif peak > 0 and s_ax < p.drop_fraction * peak and len(sim.broken()) > 0:
            failed = True
            break
        if e_ax >= p.max_strain:
            break
        tick(checkpoint, sim, frame, strain=strain, stress=stress, lateral=lateral, peak=peak, t=t,
             next_frame=next_frame)
    if bar is not None:
        bar.close()
    strain, stress, lateral = map(np.array, (strain, stress, lateral))
    e_pa = initial_slope(strain, stress)
    k = int(np.argmax(stress))
    sel = np.nonzero(stress[: k + 1] <= 0.4 * stress[k])[0]
    j = sel[-1] if len(sel) else 0
    nu = float(lateral[j] / strain[j]) if strain[j] > 0 else None
    return {
        "strain": strain.tolist(), "stress_mpa": (stress / 1e6).tolist(),
        "ucs_mpa": float(stress.max() / 1e6) if failed else None, "peak_stress_mpa": float(stress.max() / 1e6),
        "e_gpa": None if e_pa is None else e_pa / 1e9, "nu": nu, "failed": failed,
        "broken_bonds": broken_bond_table(sim), "protocol": p.__dict__.copy(),
        "deflection_mm": ((y0 - (y0 - strain * height)) / MM).tolist(),
        "force_n_per_mm": (stress * width * MM).tolist(),
    }
