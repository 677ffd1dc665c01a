"""dem: a 2D bonded-particle model (Potyondy & Cundall 2004) of metal-matrix diamond segments.

Layers, one concept per module:

- :mod:`dem.params`    micro-parameter sets (per bond family, per resolution level), validation, hashing
- :mod:`dem.packing`   dense polydisperse disc packing of a domain, reproducible by seed
- :mod:`dem.model`     a Layout + packing + parameters -> particles, rigid grain clumps, bonds
- :mod:`dem.bonds`     parallel-bond and contact-bond laws (one-bond entry points) and the bond kernel
- :mod:`dem.contacts`  linear contact with Coulomb slip, cell-list detection, rigid walls
- :mod:`dem.integrate` velocity-Verlet with local damping, stable timestep, energies
- :mod:`dem.engine`    the thin Python driver: state, chunked stepping, instability checks
- :mod:`dem.virtual`   virtual tests: three-point bend, compression, single-grit shear
- :mod:`dem.vtk`       ParaView output (imports pyvista lazily)
- :mod:`dem.api`       ``run`` and ``calibrate``, the entry points the CLI calls

SI units inside (m, N per m of out-of-plane thickness, Pa, kg, s); the 2D
model has unit out-of-plane thickness t = 1 m. Unit-suffixed names at the edges.
"""

import os as _os

# numba's OpenMP threading layer spin-waits between parallel regions; on a
# shared 2-core machine that turned a 6 us launch into 5-8 ms (measured).
# Passive waiting must be set before the OpenMP runtime starts.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .errors import DemError, DemInstabilityError

__all__ = ["DemError", "DemInstabilityError"]
