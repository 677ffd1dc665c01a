"""Sparse solver backends, the fixed free-DOF pattern, PCG reuse and the nonlocal averaging kernel.

Backends must agree with SuperLU to solver round-off on the bend system (measured: CHOLMOD and
PARDISO differ from SuperLU by ~3e-9 relative on conc-50 coarse, the conditioning of the
1e7 N/mm^3 penalties); tests use 1e-6.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from cases import get_layout
from fem import linsolve
from fem.bend import build_bend_model, run_bend
from fem.models import GridAveraging, nonlocal_averaging, nonlocal_averaging_matrix
from fem.solve import pcg


def spd(n=40, seed=0):
    rng = np.random.default_rng(seed)
    a = sp.random(n, n, density=0.1, random_state=rng)
    return (a @ a.T + n * sp.eye(n)).tocsc()


def test_bad_solver_name_is_named(trial_params, monkeypatch):
    with pytest.raises(ValueError, match=r"solver = 'mumps'.*superlu"):
        linsolve.Solver("mumps")
    import fem.bend

    def no_mesh(*a, **k):
        raise AssertionError("meshed before the solver name was checked")

    monkeypatch.setattr(fem.bend, "build_mesh", no_mesh)
    with pytest.raises(ValueError, match=r"solver = 'mumps'"):
        run_bend(get_layout("matrix"), trial_params, "coarse", solver="mumps")


@pytest.mark.parametrize("name", ["superlu", "cholmod", "pardiso", "qdldl"])
def test_backends_solve_an_spd_system(name):
    if not linsolve.available()[name]:
        pytest.skip(f"{name} not installed")
    a = spd()
    b = np.arange(a.shape[0], dtype=float)
    s = linsolve.Solver(name)
    x = s.factorize(a)(b)
    np.testing.assert_allclose(a @ x, b, rtol=1e-10, atol=1e-10)
    # the same pattern with other values: the backends that keep their analysis refactorise numerically
    a2 = (a + sp.diags(np.linspace(1.0, 9.0, a.shape[0]))).tocsc()  # the same pattern, a new diagonal
    x2 = s.factorize(a2)(b)
    np.testing.assert_allclose(a2 @ x2, b, rtol=1e-10, atol=1e-10)
    assert s.fallbacks == 0


def test_auto_is_the_first_installed_of_the_order():
    have = linsolve.available()
    assert linsolve.Solver("auto").name == next(n for n in linsolve.AUTO_ORDER if have[n])
    assert linsolve.AUTO_ORDER[-1] == "superlu"


@pytest.mark.parametrize("name", ["cholmod", "pardiso", "qdldl"])
def test_cholesky_backends_fall_back_to_superlu_on_an_indefinite_matrix(name):
    if not linsolve.available()[name]:
        pytest.skip(f"{name} not installed")
    a = sp.diags([2.0, -1.0, 3.0]).tocsc()
    s = linsolve.Solver(name)
    x = s.factorize(a)(np.array([2.0, 1.0, 3.0]))
    np.testing.assert_allclose(x, [1.0, -1.0, 1.0])
    assert s.fallbacks == 1
    # and a positive definite one of the same pattern afterwards is the backend's own again
    x = s.factorize(sp.diags([2.0, 1.0, 3.0]).tocsc())(np.array([2.0, 1.0, 3.0]))
    np.testing.assert_allclose(x, [1.0, 1.0, 1.0])
    assert s.fallbacks == 1


def test_solver_threads_caps_and_restores():
    """Inside ``solver_threads`` the OpenMP runtime (dynamic, 1 thread: the bound CHOLMOD's
    ``num_threads(4)`` regions obey) and every loaded OpenBLAS run one thread; outside, the settings
    are what they were; a factorisation under the cap solves the system as before."""
    if not linsolve.available()["cholmod"]:
        pytest.skip("cholmod not installed")
    s = linsolve.Solver("cholmod")
    gomp, blas, _ = linsolve._runtimes()
    if gomp is None and not blas:
        pytest.skip("no libgomp / OpenBLAS loaded")
    before = ((gomp.omp_get_dynamic(), gomp.omp_get_max_threads()) if gomp else None, [g() for g, _ in blas])
    with linsolve.solver_threads(1):
        if gomp is not None:
            assert gomp.omp_get_dynamic() == 1 and gomp.omp_get_max_threads() == 1
        assert all(g() == 1 for g, _ in blas)
    after = ((gomp.omp_get_dynamic(), gomp.omp_get_max_threads()) if gomp else None, [g() for g, _ in blas])
    assert after == before
    a = spd(200)
    b = np.arange(200, dtype=float)
    np.testing.assert_allclose(a @ s.factorize(a)(b), b, rtol=1e-10, atol=1e-10)
    assert [g() for g, _ in blas] == before[1]


def test_free_pattern_matrix_is_the_free_block():
    k = spd(12).tocsr()
    free = np.array([0, 2, 3, 5, 7, 8, 11])
    rows, cols = k.nonzero()
    pat = linsolve.FreePattern(12, free, [(rows, cols)])
    data = pat.data(pat.position(rows, cols), np.asarray(k[rows, cols]).ravel())
    np.testing.assert_allclose(pat.csc(data).toarray(), k[free][:, free].toarray())
    dense = k.toarray()
    i, j = next((i, j) for i in free for j in free if dense[i, j] == 0)
    with pytest.raises(RuntimeError, match="outside the fixed pattern"):
        pat.position(np.array([i]), np.array([j]))
    assert pat.position(np.array([1]), np.array([1]))[0] == -1  # a constrained DOF: dropped


def test_pcg_with_a_nearby_factorisation():
    a = spd(60)
    b = np.ones(60)
    lu = linsolve.Solver("superlu").factorize(a)
    x, it = pcg(a, b, lu)
    assert it == 0 and np.allclose(a @ x, b)
    a2 = a + sp.diags(np.r_[np.zeros(58), 5.0, 5.0]).tocsc()  # a rank-2 change
    x, it = pcg(a2, b, lu, maxiter=8)
    assert x is not None and 0 < it <= 3
    np.testing.assert_allclose(a2 @ x, b, rtol=1e-8, atol=1e-8)


def test_solvers_give_the_same_bend_forces(trial_params):
    """The elastic matrix-only bend with SuperLU and with the default backend: the same forces to
    solver round-off (the backend changes the cost, not the result)."""
    f = {}
    for name in ("superlu", "auto"):
        res = run_bend(get_layout("matrix"), trial_params, "coarse", fracture=False, elastic_travel_mm=0.3,
                       solver=name)
        f[name] = np.array(res.line_force_n_per_mm)
    np.testing.assert_allclose(f["auto"], f["superlu"], rtol=1e-6)


def test_nonlocal_kernel_matches_brute_force():
    rng = np.random.default_rng(3)
    xy = rng.random((400, 2)) * [3.0, 1.0]
    area = rng.random(400) + 0.5
    mask = rng.random(400) < 0.8
    l = 0.2
    w = nonlocal_averaging_matrix(xy, area, mask, l).toarray()
    d2 = np.sum((xy[:, None, :] - xy[None, :, :]) ** 2, axis=-1)
    g = np.where(d2 <= (3 * l) ** 2, area[None, :] * np.exp(-d2 / (2 * l * l)), 0.0) * mask[None, :] * mask[:, None]
    ref = np.divide(g, g.sum(axis=1, keepdims=True), out=np.zeros_like(g), where=g.sum(axis=1, keepdims=True) > 0)
    np.testing.assert_allclose(w, ref, atol=1e-14)
    np.testing.assert_allclose(w[mask].sum(axis=1), 1.0)


def test_pattern_covers_every_contact_candidate(trial_params):
    model, _ = build_bend_model(get_layout("matrix"), trial_params, "coarse")
    rows, cols = model.contact.entries()
    pos = model.pattern.position(rows, cols)
    assert np.all(pos[np.isin(rows, model.free) & np.isin(cols, model.free)] >= 0)


def test_grid_averaging_is_close_to_the_explicit_matrix(trial_params):
    """A bending-like field (tension at the bottom face, peaked at midspan) on the coarse matrix bar:
    the background-grid average differs from the explicit one by < 0.5 % of the maximum (measured
    0.26 %: the bilinear spreads widen the kernel to l_eff = 1.007 l)."""
    model, _ = build_bend_model(get_layout("matrix"), trial_params, "coarse")
    cen = model.bulk.mesh.p[:, model.bulk.mesh.t].mean(axis=1).T
    m = model.crack_mask
    e = np.maximum(0, 3 - cen[:, 1]) * np.exp(-(cen[:, 0] - 15) ** 2 / 2)
    a = GridAveraging(cen, model.bulk.area, m, 0.25) @ e
    b = nonlocal_averaging_matrix(cen, model.bulk.area, m, 0.25) @ e
    assert np.abs(a[m] - b[m]).max() < 5e-3 * b[m].max()
    assert np.all(a[~m] == 0)
    with pytest.raises(ValueError, match="method = 'fft'"):
        nonlocal_averaging(cen, model.bulk.area, m, 0.25, method="fft")


def test_crack_branches_separate_two_cracks():
    """Two vertical cracks 3 mm apart: the averaged path lies between them, the branches find both."""
    from fem.post import crack_branches_mm, crack_path_mm

    y = np.arange(0.0, 3.0, 0.05)
    pts = np.vstack([np.column_stack((np.full_like(y, 13.5), y)), np.column_stack((np.full_like(y[:30], 16.5), y[:30]))])
    path, spread = crack_path_mm(pts)
    assert abs(path[0][0] - 15.0) < 1e-9 and spread[0] == pytest.approx(3.0)
    b = crack_branches_mm(pts)
    assert len(b) == 2
    assert b[0]["points"] == y.size and all(abs(p[0] - 13.5) < 1e-9 for p in b[0]["path_mm"])
    assert all(abs(p[0] - 16.5) < 1e-9 for p in b[1]["path_mm"])
    assert b[1]["y_range_mm"] == pytest.approx([0.0, y[29]])
    assert crack_branches_mm(np.array([[1.0, 1.0]])) == []


@pytest.mark.parametrize("name", ["superlu", "cholmod", "pardiso", "qdldl"])
def test_a_solve_outlives_its_solver(name):
    """``Solver(name).factorize(a)`` used as a one-off: the returned solve keeps the factor alive (PARDISO
    frees its factor with the Solver; a solve that outlived it crashed the process)."""
    import gc

    if not linsolve.available()[name]:
        pytest.skip(f"{name} not installed")
    a = spd(200)
    b = np.arange(200, dtype=float)
    solve = linsolve.Solver(name).factorize(a)
    gc.collect()
    np.testing.assert_allclose(a @ solve(b), b, rtol=1e-10, atol=1e-10)
