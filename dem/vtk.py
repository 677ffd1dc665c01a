"""ParaView output: particles as .vtp (points with radius, velocity, displacement, stress, family,
damage), bonds as .vtp lines with their state, and .pvd time series.

pyvista is imported lazily (only here, only when a frame is written).
Lengths in mm in the files (the edges of the solver), velocities in m/s,
stresses in MPa.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

MM = 1e-3


def particle_stress(sim) -> np.ndarray:
    """Average stress in each disc, sigma_ij = -(1 / (pi r^2)) sum_c (x_c - x_p)_i F_j (MPa), (n, 3) xx, yy, xy.

    Sign: tension positive. Bond forces only (contacts are small before failure)."""
    n = sim.n
    s = np.zeros((n, 3))
    bi, bj = sim.bi, sim.bj
    d = sim.x[bj] - sim.x[bi]
    L = np.linalg.norm(d, axis=1)[:, None]
    nrm = d / np.maximum(L, 1e-300)
    F = sim.bforce                      # on j; -F on i
    for idx, arm, sign in ((bj, -nrm * sim.r[bj][:, None], 1.0), (bi, nrm * sim.r[bi][:, None], -1.0)):
        Fp = sign * F
        np.add.at(s[:, 0], idx, arm[:, 0] * Fp[:, 0])
        np.add.at(s[:, 1], idx, arm[:, 1] * Fp[:, 1])
        np.add.at(s[:, 2], idx, 0.5 * (arm[:, 0] * Fp[:, 1] + arm[:, 1] * Fp[:, 0]))
    return s / (np.pi * sim.r**2)[:, None] / 1e6


class VtkSeries:
    """Writes frames ``particles_NNNN.vtp`` + ``bonds_NNNN.vtp`` and, on close, two .pvd files."""

    def __init__(self, out_dir, prefix: str = "dem"):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix
        self.frames: list[tuple[float, str, str]] = []

    def __call__(self, sim, t: float):
        import pyvista as pv

        k = len(self.frames)
        pts = np.column_stack((sim.x / MM, np.zeros(sim.n)))
        cloud = pv.PolyData(pts)
        cloud["radius_mm"] = sim.r / MM
        cloud["velocity_m_s"] = np.column_stack((sim.v, np.zeros(sim.n)))
        cloud["displacement_mm"] = np.column_stack(((sim.x - sim.x0) / MM, np.zeros(sim.n)))
        st = particle_stress(sim)
        cloud["stress_xx_mpa"] = st[:, 0]
        cloud["stress_yy_mpa"] = st[:, 1]
        cloud["stress_xy_mpa"] = st[:, 2]
        cloud["family"] = sim.pfam.astype(np.int32)
        cloud["grain"] = sim.model.grain.astype(np.int32)
        nb = np.bincount(np.concatenate((sim.bi, sim.bj)), minlength=sim.n)
        broken = sim.brk_step >= 0
        nbk = np.bincount(np.concatenate((sim.bi[broken], sim.bj[broken])), minlength=sim.n)
        cloud["damage"] = np.where(nb > 0, nbk / np.maximum(nb, 1), 0.0)
        pname = f"{self.prefix}_particles_{k:04d}.vtp"
        cloud.save(self.dir / pname)
        lines = np.column_stack((np.full(len(sim.bi), 2), sim.bi, sim.bj)).ravel()
        bonds = pv.PolyData(pts, lines=lines)
        state = np.where(sim.pb_ok == 1, 0, np.where(sim.cb_ok == 1, 1, 2)).astype(np.int32)
        bonds.cell_data["state"] = state           # 0 parallel bond intact, 1 contact bond only, 2 broken
        bonds.cell_data["family"] = sim.bfam.astype(np.int32)
        bonds.cell_data["break_mode"] = sim.brk_mode.astype(np.int32)
        bname = f"{self.prefix}_bonds_{k:04d}.vtp"
        bonds.save(self.dir / bname)
        self.frames.append((t, pname, bname))

    def close(self) -> list[Path]:
        out = []
        for col, name in ((1, "particles"), (2, "bonds")):
            rows = "\n".join(f'    <DataSet timestep="{f[0]:.9g}" group="" part="0" file={quoteattr(f[col])}/>'
                             for f in self.frames)
            text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                    f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")
            path = self.dir / f"{self.prefix}_{name}.pvd"
            path.write_text(text)
            out.append(path)
        return out
