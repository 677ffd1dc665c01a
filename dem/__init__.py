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

# How numba's OpenMP workers wait between parallel regions; it must be set before the
# OpenMP runtime starts, so it follows the thread count asked for at import
# (DTRS_DEM_THREADS, dem.engine.threads_for). One thread never enters a parallel region
# (the serial twins run), so only the two-thread case matters. Measured on this 2-core
# machine (2026-12-14): with the other core idle a region costs 4.5 us spinning (ACTIVE)
# against 56-110 us sleeping (PASSIVE: each region wakes a halted vCPU), which made the
# coarse segment bend 31.1 s on two threads spinning and 97.5 s sleeping (44.1 s on one);
# with another process on the other core spinning turned a region into 5-8 ms. Two threads
# are asked for only on an idle machine, so they spin; an explicit OMP_WAIT_POLICY wins.
_threads = _os.environ.get("DTRS_DEM_THREADS", "").strip()
_os.environ.setdefault("OMP_WAIT_POLICY", "ACTIVE" if _threads.isdigit() and int(_threads) >= 2 else "PASSIVE")

from .errors import DemError, DemInstabilityError

__all__ = ["DemError", "DemInstabilityError"]
