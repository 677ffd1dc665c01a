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
- :mod:`dem.record`    one virtual test run, its input checks, the result record and the run cache
- :mod:`dem.calibrate` the calibration that writes the parameter file
- :mod:`dem.api`       ``run`` and ``calibrate``, the entry points the CLI calls

SI units inside (m, N per m of out-of-plane thickness, Pa, kg, s); the 2D
model has unit out-of-plane thickness t = 1 m. Unit-suffixed names at the edges.
"""

import os as _os

# How numba's OpenMP workers wait between parallel regions. The OpenMP runtime reads OMP_WAIT_POLICY
# when numba starts its threads (at the first parallel region, not at import), so the policy follows
# the thread count asked for: DTRS_DEM_THREADS here, or later dem.api.set_threads (the CLI's --threads),
# which sets both before the first run. One thread never enters a parallel region (the serial twins
# run), so only two or more matter. They spin (ACTIVE): a sleeping worker (PASSIVE) is woken at every
# region, which on an idle 2-core machine made a coarse segment bend about three times slower than
# spinning; with another process on the other core spinning is slower still, so two threads are for
# an otherwise idle machine only (docs/speed.md). An explicit OMP_WAIT_POLICY wins.
WAIT_POLICY_GIVEN = "OMP_WAIT_POLICY" in _os.environ
_threads = _os.environ.get("DTRS_DEM_THREADS", "").strip()
_os.environ.setdefault("OMP_WAIT_POLICY", "ACTIVE" if _threads.isdigit() and int(_threads) >= 2 else "PASSIVE")

from .errors import DemError, DemInstabilityError

__all__ = ["DemError", "DemInstabilityError"]
