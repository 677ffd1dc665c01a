"""Sparse direct solvers for the (symmetric positive definite) Newton systems, with a fixed pattern.

Every system the FEM solves is K_ff du = -r_f on the free DOFs, with K the sum
of the bulk stiffness (1 - d_e) K_e, the cohesive penalty tangent and the
contact tangent -- all symmetric, and positive definite while the bar sits on
its pins. :class:`FreePattern` fixes the sparsity of K_ff once (bulk +
cohesive + every candidate contact node's 2 x 2 block), so each assembly is
one ``np.bincount`` into a fixed CSR array and a Cholesky factorisation can
reuse its symbolic analysis (ordering, elimination tree) for the whole run.

Backends (``solver=``), measured in ``bench/fem_bench.py`` (docs/speed.md):

- ``pardiso``: MKL PARDISO through pypardiso (wheels: ``pip install dtrs[fast]``),
  as a symmetric positive definite (``mtype = 2``) Cholesky of the upper
  triangle; the symbolic analysis (phase 11) is done once per pattern, each
  factorisation is numeric only (phase 22), each solve (phase 33) without
  MKL's default iterative refinement (it tripled a solve and did not lower
  the residual of these penalty-conditioned systems).
- ``cholmod``: CHOLMOD supernodal Cholesky (scikit-sparse, built against an apt
  SuiteSparse: ``pip install dtrs[cholmod]``); analysis once per pattern.
- ``qdldl``: the QDLDL LDL^T factorisation (a small wheel, always installed),
  AMD ordering and elimination tree once per pattern, numeric refactorisation
  (``Solver.update``) after.
- ``superlu``: scipy's SuperLU with diagonal pivoting (``SymmetricMode``) and
  MMD on A^T + A (always installed; the last fallback).
- ``auto`` (default): the first of ``AUTO_ORDER`` that imports here.

A factorisation that finds the matrix not positive definite (a grain that has
lost all its interface stiffness, the bar lifted off a pin) is redone by
SuperLU (``Solver.fallbacks`` counts them): CHOLMOD raises, PARDISO returns
an error code, QDLDL gives a non-positive pivot in D.

Threads: Debian's CHOLMOD (SuiteSparse 5) opens its supernodal OpenMP
regions with a compiled-in ``num_threads(4)``, which OMP_NUM_THREADS does not
override, and it calls the system OpenBLAS (pthreads, as many threads as
cores unless OPENBLAS_NUM_THREADS says otherwise). On the shared 2-core
machine those threads spent more time spinning and in futex calls than the
factorisation itself (3.8 M futex calls for 99 factorisations under strace;
0.13 s per conc-50 coarse factorisation instead of 0.04-0.05 s with one
thread): see docs/speed.md. :func:`solver_threads` caps both, for the
calling thread and only while CHOLMOD runs (``CHOLMOD_THREADS``, default 1,
or the environment variable ``DTRS_FEM_SOLVER_THREADS``). CHOLMOD's OpenMP
regions only copy A into the factor, so their thread count does not change a
result; the BLAS's does, at round-off (1e-11 relative on a peak force).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib
import os
import warnings
import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import FEMInputError

SOLVERS = ("auto", "pardiso", "cholmod", "qdldl", "superlu")
#: what ``solver="auto"`` picks: the first that imports (fastest first; bench/fem_bench.json)
AUTO_ORDER = ("pardiso", "cholmod", "qdldl", "superlu")
#: what each optional backend needs installed
PACKAGES = {"pardiso": "pypardiso and mkl (pip install 'dtrs[fast]')",
            "cholmod": "scikit-sparse, built against libsuitesparse-dev (pip install 'dtrs[cholmod]')",
            "qdldl": "qdldl (pip install qdldl)"}

# threads of CHOLMOD's OpenMP regions and of the BLAS it calls, while it runs (None or 0: leave the
# runtimes' own settings alone); the environment variable DTRS_FEM_SOLVER_THREADS overrides it
def _threads_from_env(default: int = 1) -> int:
    v = os.environ.get("DTRS_FEM_SOLVER_THREADS", "").strip()
    if not v:
        return default
    try:
        n = int(v)
    except ValueError:
        warnings.warn(f"DTRS_FEM_SOLVER_THREADS = {v!r}: not an integer; using {default}")
        return default
    return max(n, 0)


CHOLMOD_THREADS: int | None = _threads_from_env()
_RUNTIMES = None


# (get, set) thread-count functions of the OpenBLAS builds a process may hold: the system one that
# CHOLMOD calls, and numpy's and scipy's bundled copies (prefixed names)
_BLAS_NAMES = (("openblas_get_num_threads", "openblas_set_num_threads"),
               ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
               ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"))


def _runtimes(refresh: bool = False):
    """(libgomp or None, [(get, set) of each loaded OpenBLAS], MKL's mkl_rt or None), cached; ``refresh``
    rescans the libraries loaded in this process (after an import that may have loaded one)."""
    global _RUNTIMES
    if _RUNTIMES is None or refresh:
        gomp = None
        try:
            gomp = ctypes.CDLL("libgomp.so.1")
            gomp.omp_get_dynamic.restype = gomp.omp_get_max_threads.restype = ctypes.c_int
        except (OSError, AttributeError):
            gomp = None
        blas, seen = [], set()
        for path in [p for p in _loaded_libraries() if "openblas" in p]:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for get_name, set_name in _BLAS_NAMES:
                get, put = getattr(lib, get_name, None), getattr(lib, set_name, None)
                if get is None or put is None:
                    continue
                key = ctypes.cast(put, ctypes.c_void_p).value
                if key not in seen:
                    seen.add(key)
                    get.restype = ctypes.c_int
                    blas.append((get, put))
                break
        mkl = None
        if any("mkl_rt" in p for p in _loaded_libraries()):
            try:
                mkl = ctypes.CDLL(next(p for p in _loaded_libraries() if "mkl_rt" in p))
                mkl.MKL_Set_Num_Threads_Local.restype = ctypes.c_int
                mkl.MKL_Set_Num_Threads_Local.argtypes = [ctypes.c_int]
            except (OSError, AttributeError):
                mkl = None
        _RUNTIMES = (gomp, blas, mkl)
    return _RUNTIMES


def _loaded_libraries() -> list[str]:
    try:
        with open("/proc/self/maps") as fh:
            return sorted({ln.split()[-1] for ln in fh if ".so" in ln})
    except OSError:
        return []


@contextlib.contextmanager
def solver_threads(n: int | None = None):
    """Run with at most ``n`` threads (default :data:`CHOLMOD_THREADS`) in CHOLMOD's own OpenMP
    regions and in every OpenBLAS loaded (CHOLMOD's, numpy's, scipy's); the settings are restored
    on exit. :meth:`fem.solve.Model.solve_step` runs inside it (capping numpy's and scipy's OpenBLAS
    as well as CHOLMOD's took conc-50 coarse from 42 s to 20 s beside a DEM job; docs/speed.md).

    CHOLMOD's regions carry an explicit ``num_threads`` clause, which overrides
    ``omp_set_num_threads`` but not dynamic adjustment, whose bound never exceeds nthreads-var: so
    both are set (OpenMP 4.5, 2.5.1). Only the calling thread's OpenMP settings change."""
    n = CHOLMOD_THREADS if n is None else n
    if not n:
        yield
        return
    gomp, blas, mkl = _runtimes()
    saved_omp = (gomp.omp_get_dynamic(), gomp.omp_get_max_threads()) if gomp is not None else None
    saved_blas = [get() for get, _ in blas]
    # MKL (PARDISO): a thread-local count; the call returns the previous local value (0: none set)
    saved_mkl = mkl.MKL_Set_Num_Threads_Local(int(n)) if mkl is not None else None
    if gomp is not None:
        gomp.omp_set_dynamic(1)
        gomp.omp_set_num_threads(int(n))
    for (_, put), m in zip(blas, saved_blas):
        if m != n:
            put(int(n))
    try:
        yield
    finally:
        if gomp is not None:
            gomp.omp_set_num_threads(saved_omp[1])
            gomp.omp_set_dynamic(saved_omp[0])
        for (_, put), m in zip(blas, saved_blas):
            if m != n:
                put(m)
        if mkl is not None:
            mkl.MKL_Set_Num_Threads_Local(saved_mkl)


def available() -> dict[str, bool]:
    """Which backends import here (looked up once per process)."""
    return dict(_available())


@functools.lru_cache(maxsize=None)
def _available() -> dict[str, bool]:
    out = {"superlu": True}
    for name, module in (("pardiso", "pypardiso"), ("cholmod", "sksparse.cholmod"), ("qdldl", "qdldl")):
        try:
            mod = importlib.import_module(module)
            if name == "pardiso":
                ps = mod.PyPardisoSolver()  # pypardiso imports without MKL and fails here
                # without PYPARDISO_MKL_RT every PyPardisoSolver() searches sys.prefix for mkl_rt (about 1 s
                # each, several per bend run): name the library it found once
                os.environ.setdefault("PYPARDISO_MKL_RT", ps.libmkl._name)
            out[name] = True
        except (ImportError, OSError):
            out[name] = False
    return out


def resolve(solver: str) -> str:
    """The backend a name means here; ValueError for an unknown one, ImportError for a missing one."""
    if solver not in SOLVERS:
        raise FEMInputError(f"solver = {solver!r}: allowed {list(SOLVERS)}")
    have = available()
    if solver == "auto":
        return next(name for name in AUTO_ORDER if have[name])
    if not have[solver]:
        raise ImportError(f"solver = {solver!r} needs {PACKAGES[solver]}, which is not installed; "
                          f"use 'auto' or 'superlu'")
    return solver


class FreePattern:
    """The fixed CSR pattern of K_ff (free DOFs only) and the map from global (row, col) entries into it.

    ``entries``: list of (rows, cols) arrays of global DOFs that may ever be
    non-zero. Entries touching a constrained DOF are dropped (``position``
    returns -1 for them)."""

    def __init__(self, ndofs: int, free: np.ndarray, entries):
        self.ndofs = int(ndofs)
        self.free = np.asarray(free)
        self.nf = int(self.free.size)
        self.fmap = np.full(self.ndofs, -1, dtype=np.int64)
        self.fmap[self.free] = np.arange(self.nf)
        keys = []
        for rows, cols in entries:
            fr, fc = self.fmap[np.asarray(rows).ravel()], self.fmap[np.asarray(cols).ravel()]
            ok = (fr >= 0) & (fc >= 0)
            keys.append(fr[ok] * self.nf + fc[ok])
        self.ukey = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
        r = self.ukey // self.nf
        self.indices = (self.ukey % self.nf).astype(np.int32)
        self.indptr = np.searchsorted(r, np.arange(self.nf + 1)).astype(np.int32)
        self.nnz = int(self.ukey.size)

    def position(self, rows, cols) -> np.ndarray:
        """Index into the data array for each global entry, -1 where a DOF is constrained."""
        fr, fc = self.fmap[np.asarray(rows).ravel()], self.fmap[np.asarray(cols).ravel()]
        ok = (fr >= 0) & (fc >= 0)
        pos = np.full(fr.shape, -1, dtype=np.int64)
        key = fr[ok] * self.nf + fc[ok]
        p = np.searchsorted(self.ukey, key)
        if np.any(p >= self.nnz) or np.any(self.ukey[np.minimum(p, self.nnz - 1)] != key):
            raise RuntimeError("FreePattern: an entry outside the fixed pattern (an operator's DOFs changed)")
        pos[ok] = p
        return pos

    def data(self, pos: np.ndarray, vals: np.ndarray) -> np.ndarray:
        ok = pos >= 0
        return np.bincount(pos[ok], weights=np.asarray(vals).ravel()[ok], minlength=self.nnz)

    def csc(self, data: np.ndarray) -> sp.csc_matrix:
        """The matrix as CSC. K_ff is symmetric, so its CSR arrays are also its CSC arrays."""
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.nf, self.nf))


class Solver:
    """Factorise K_ff (a :class:`FreePattern`'s data) and return rhs -> K_ff^-1 rhs."""

    def __init__(self, solver: str = "auto"):
        self.name = resolve(solver)
        if self.name in ("cholmod", "pardiso"):
            importlib.import_module("sksparse.cholmod" if self.name == "cholmod" else "pypardiso")
            _runtimes(refresh=True)  # CHOLMOD's OpenBLAS and libgomp, or MKL, is loaded now
        self.requested = solver
        self._analysis = None
        self._pattern_key = None
        self.fallbacks = 0
        self.factorizations = 0

    def factorize(self, a: sp.csc_matrix):
        self.factorizations += 1
        if self.name == "cholmod":
            return self._cholmod(a)
        if self.name == "pardiso":
            return self._pardiso(a)
        if self.name == "qdldl":
            return self._qdldl(a)
        return superlu(a)

    def _same_pattern(self, a) -> bool:
        key = (a.shape, a.nnz, hash(a.indices[:: max(1, a.nnz // 997)].tobytes()))
        same = key == self._pattern_key and self._analysis is not None
        self._pattern_key = key
        return same

    def _cholmod(self, a):
        """CHOLMOD supernodal Cholesky: the symbolic analysis once per pattern, a numeric factorisation
        each call; a matrix that is not positive definite goes to SuperLU."""
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, analyze

        if not self._same_pattern(a):
            with warnings.catch_warnings(), solver_threads():
                warnings.simplefilter("ignore")
                self._analysis = analyze(a, mode="supernodal")
        try:
            with warnings.catch_warnings(), solver_threads():
                warnings.simplefilter("ignore")
                fac = self._analysis.cholesky(a)
        except CholmodNotPositiveDefiniteError:
            self.fallbacks += 1
            return superlu(a)

        def solve(rhs, fac=fac):
            with solver_threads():
                return fac(rhs)

        return solve

    def _pardiso(self, a):
        """PARDISO, real symmetric positive definite (mtype 2) on the upper triangle in CSR: analysis
        (phase 11) when the pattern changes, numeric factorisation (22) each call, solve (33). Since
        K_ff is symmetric its CSC arrays are its CSR arrays; the upper triangle is the entries with
        column >= row."""
        import pypardiso

        if not self._same_pattern(a):
            self.release()
            rows = np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))
            upper = a.indices >= rows
            indptr = np.concatenate(([0], np.cumsum(np.bincount(rows[upper], minlength=a.shape[0])))).astype(np.int32)
            ps = pypardiso.PyPardisoSolver(mtype=2)
            self._analysis = (ps, upper, a.indices[upper].astype(np.int32), indptr)
            # PARDISO keeps its factor in MKL's memory until phase -1: free it with this Solver
            self._finalizer = weakref.finalize(self, _pardiso_free, ps)
            ps.set_phase(11)
            mat = sp.csr_matrix((a.data[upper], self._analysis[2], indptr), shape=a.shape)
            with solver_threads():
                ps._call_pardiso(mat, np.zeros((a.shape[0], 1)))
            # phase 11 with iparm[0] = 0 wrote MKL's defaults into iparm, among them iparm[7] = 2 iterative
            # refinement steps per solve; keep those defaults (iparm[0] = 1) but do none (iparm[7] = 0, and no
            # pivot is perturbed in a Cholesky): on a conc-50 coarse K_ff the two steps tripled a back-solve
            # (0.040 against 0.014 s of CPU) for a relative residual of 1.30e-8 against 1.62e-8
            # (bench/fem_run_cost.py --linear-system, bench/fem_run_cost.json)
            ps.iparm[0], ps.iparm[7] = 1, 0
        ps, upper, indices, indptr = self._analysis
        mat = sp.csr_matrix((np.ascontiguousarray(a.data[upper]), indices, indptr), shape=a.shape)
        try:
            ps.set_phase(22)
            with solver_threads():
                ps._call_pardiso(mat, np.zeros((a.shape[0], 1)))
        except pypardiso.pardiso_wrapper.PyPardisoError:
            self.fallbacks += 1  # not positive definite (error -4: zero or negative pivot)
            return superlu(a)

        def solve(rhs, mat=mat, owner=self):
            # ``owner`` keeps this Solver (and so PARDISO's factor, freed with it) alive while the solve lives
            ps.set_phase(33)
            with solver_threads():
                x = ps._call_pardiso(mat, np.asfortranarray(np.asarray(rhs, float).reshape(-1, 1)))
            return x.reshape(np.shape(rhs))

        return solve

    def release(self) -> None:
        """Free a PARDISO factor held in MKL's memory (a no-op for the other backends, whose factors
        are Python objects)."""
        fin = getattr(self, "_finalizer", None)
        if fin is not None:
            fin()
            self._finalizer = None

    def _qdldl(self, a):
        """QDLDL on the upper triangle (CSC): the first call orders and analyses, later calls with the
        same pattern refactorise numerically. A non-positive pivot (D <= 0) means the matrix is not
        positive definite: SuperLU takes that factorisation."""
        import qdldl

        same = self._same_pattern(a)
        if not same:
            cols = np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))
            keep = a.indices <= cols  # CSC: row <= column
            indptr = np.concatenate(([0], np.cumsum(np.bincount(cols[keep], minlength=a.shape[0]))))
            self._upper = (keep, a.indices[keep], indptr)
        keep, indices, indptr = self._upper
        upper = sp.csc_matrix((a.data[keep], indices, indptr), shape=a.shape)
        try:
            if same:
                self._analysis.update(upper, upper=True)
            else:
                self._analysis = qdldl.Solver(upper, upper=True)
        except (ValueError, RuntimeError):
            self._analysis, self._pattern_key = None, None  # a zero pivot: analyse afresh next time
            self.fallbacks += 1
            return superlu(a)
        fac = self._analysis
        if not np.all(fac.factors()[1] > 0):
            self.fallbacks += 1
            return superlu(a)
        return fac.solve


def _pardiso_free(ps) -> None:
    try:
        ps.free_memory(everything=True)
    except Exception:  # noqa: BLE001 -- at interpreter exit MKL may be gone already
        pass


def superlu(a: sp.csc_matrix):
    # SymmetricMode (diagonal pivots) with MMD on A^T + A: 0.07 s at 17k DOFs where the default
    # options took 1 s (measured; bench/fem_bench.py)
    return spla.splu(a.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}).solve
