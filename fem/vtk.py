"""VTK output for ParaView: one .vtu per written load step and a .pvd series.

Point data: ``displacement_mm`` (3 components, z = 0), ``interface_opening_mm``
(|u_matrix - u_grain| at interface nodes, 0 elsewhere), ``interface_damage``.
Cell data: ``stress_mpa`` (sxx, syy, sxy, nominal, i.e. damaged), ``damage``
(matrix crack band), ``grain`` (-1 matrix). meshio writes the files; it is
imported here only.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np


class VTKSeries:
    def __init__(self, out_dir, fmesh, stem: str = "fem"):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.fmesh = fmesh
        self.stem = stem
        self.entries: list[tuple[float, str]] = []

    def write(self, time_value: float, model) -> Path:
        import meshio

        mesh = self.fmesh.mesh
        u = model.u
        n = mesh.p.shape[1]
        disp = np.zeros((n, 3))
        disp[:, 0], disp[:, 1] = u[0::2], u[1::2]
        opening = np.zeros(n)
        idmg = np.zeros(n)
        itf = self.fmesh.interface
        if itf.count and model.coh_damage is not None:
            for j in (0, 1):
                m, g = itf.nodes[:, j], itf.nodes[:, 2 + j]
                o = np.hypot(u[2 * m] - u[2 * g], u[2 * m + 1] - u[2 * g + 1])
                opening[m] = np.maximum(opening[m], o)
                idmg[m] = np.maximum(idmg[m], model.coh_damage[:, j])
        stress = model.bulk.stress(u, model.damage)
        pts = np.zeros((n, 3))
        pts[:, :2] = mesh.p.T
        out = meshio.Mesh(
            pts, [("triangle", mesh.t.T)],
            point_data={"displacement_mm": disp, "interface_opening_mm": opening, "interface_damage": idmg},
            cell_data={"stress_mpa": [stress], "damage": [model.damage],
                       "grain": [self.fmesh.grain_of_element.astype(np.int32)]},
        )
        name = f"{self.stem}_{len(self.entries):04d}.vtu"
        meshio.write(self.dir / name, out)
        self.entries.append((float(time_value), name))
        self.write_pvd()
        return self.dir / name

    def write_pvd(self) -> Path:
        lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1">', "<Collection>"]
        for t, name in self.entries:
            lines.append(f'<DataSet timestep="{t:.8g}" part="0" file={quoteattr(name)}/>')
        lines += ["</Collection>", "</VTKFile>"]
        path = self.dir / f"{self.stem}.pvd"
        path.write_text("\n".join(lines) + "\n")
        return path
