"""Material laws as small functions and factories (scikit-fem style).

Units: mm, N, MPa (= N/mm^2); energies per area in N/mm (= kJ/m^2);
cohesive penalty stiffness in N/mm^3. The solver loop never sees a formula:
it calls the callables these factories return.

- :func:`plane_stress_matrix`: the 3 x 3 plane-stress elasticity matrix.
- :func:`elasticity_form`: the skfem bilinear form with element-wise E, nu.
- :func:`rankine_equivalent_strain`: <sigma_1> / E of the effective stress.
- :func:`crack_band_exponential`: crack-band damage with exponential
  softening (Bazant & Oh 1983, Mater. Struct. 16:155; Jirasek & Bauer 2012,
  Comput. Struct. 110:1 for the element-size scaling).
- :func:`bilinear_mixed_mode`: the cohesive traction-separation law of
  Camanho & Davila (2002, NASA/TM-2002-211737), bilinear, with the
  Benzeggagh-Kenane (1996, Compos. Sci. Technol. 56:439) mixed-mode energy,
  irreversible damage and no interpenetration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem import BilinearForm
from skfem.helpers import ddot, sym_grad, trace, eye


# ------------------------------------------------------------------ elastic
def plane_stress_matrix(e_mpa: float, nu: float) -> np.ndarray:
    """Voigt plane-stress matrix C (MPa), strain order (exx, eyy, 2 exy).

        C = E / (1 - nu^2) [[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]]
    """
    return e_mpa / (1.0 - nu**2) * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]])


def plane_stress_lame(e_mpa, nu):
    """Lame constants of plane stress: lambda* = E nu / (1 - nu^2), mu = E / (2 (1 + nu))."""
    return e_mpa * nu / (1.0 - nu**2), e_mpa / (2.0 * (1.0 + nu))


@BilinearForm
def elasticity_form(u, v, w):
    """sigma(u) : eps(v) with element-wise plane-stress Lame fields w.lam, w.mu (MPa)."""
    eps_u, eps_v = sym_grad(u), sym_grad(v)
    sig = 2.0 * w.mu * eps_u + w.lam * eye(trace(eps_u), 2)
    return ddot(sig, eps_v)


# ---------------------------------------------------------- matrix fracture
def rankine_equivalent_strain(stress_mpa: np.ndarray, e_mpa: float) -> np.ndarray:
    """Equivalent strain <sigma_1> / E from effective (undamaged) stresses (..., 3) = (sxx, syy, sxy).

    Rankine: only tension damages; sigma_1 the major principal stress.
    """
    sxx, syy, sxy = stress_mpa[..., 0], stress_mpa[..., 1], stress_mpa[..., 2]
    s1 = 0.5 * (sxx + syy) + np.sqrt(0.25 * (sxx - syy) ** 2 + sxy**2)
    return np.maximum(s1, 0.0) / e_mpa


def rankine_strain_gradient(stress_mpa: np.ndarray, e_mpa, nu) -> np.ndarray:
    """d eps_eq / d eps (Voigt, engineering shear) of the Rankine equivalent strain, (..., 3).

    d sigma_1 / d sigma = (1/2 + c, 1/2 - c, sxy / R) with c = (sxx - syy) / (4 R),
    R = sqrt(((sxx - syy) / 2)^2 + sxy^2); then d eps_eq / d eps = C (d sigma_1 / d sigma) / E.
    """
    sxx, syy, sxy = stress_mpa[..., 0], stress_mpa[..., 1], stress_mpa[..., 2]
    r = np.sqrt(0.25 * (sxx - syy) ** 2 + sxy**2)
    r = np.where(r > 0, r, 1.0)
    c = (sxx - syy) / (4.0 * r)
    gxx, gyy, gxy = 0.5 + c, 0.5 - c, sxy / r
    f = 1.0 / (1.0 - nu**2)  # C / E
    return np.stack((f * (gxx + nu * gyy), f * (gyy + nu * gxx), f * 0.5 * (1.0 - nu) * gxy), axis=-1)


@dataclass(frozen=True)
class CrackBand:
    """Crack-band damage with exponential softening, energy regularised by the element width h.

    Uniaxial law: sigma = E eps up to the strength ft at kappa0 = ft / E, then
    sigma = ft exp(-(kappa - kappa0) / eps_s). The energy dissipated per unit
    volume is g = ft^2 / (2 E) + ft eps_s; the crack band sets g h = Gc, so

        eps_s(h) = Gc / (ft h) - kappa0 / 2                              (1)

    which needs h < 2 E Gc / ft^2 (else the element snaps back: an error).
    Damage from the history kappa = max eps_eq:

        d = 1 - (kappa0 / kappa) exp(-(kappa - kappa0) / eps_s),  kappa > kappa0   (2)
    """

    e_mpa: float
    ft_mpa: float
    gc_n_per_mm: float
    nonlocal_length_mm: float | None = None
    d_max: float = 1.0 - 1e-6  # residual stiffness: keeps the system regular; costs < 1e-3 of Gc

    @property
    def kappa0(self) -> float:
        return self.ft_mpa / self.e_mpa

    def band_width_mm(self) -> float:
        """Width of the damage band that regularises the softening: the element size for a local
        crack band; 2 l for the nonlocal version (a Gaussian of length l localises into about 2 l)."""
        if self.nonlocal_length_mm is None:
            raise ValueError("local crack band: the band width is the element size")
        return 2.0 * self.nonlocal_length_mm

    def max_element_size_mm(self) -> float:
        return 2.0 * self.e_mpa * self.gc_n_per_mm / self.ft_mpa**2

    def softening_strain(self, h_mm: np.ndarray) -> np.ndarray:
        h_mm = np.asarray(h_mm, dtype=float)
        eps_s = self.gc_n_per_mm / (self.ft_mpa * h_mm) - 0.5 * self.kappa0
        if np.any(eps_s <= 0):
            raise ValueError(
                f"crack band: element size up to {float(np.max(h_mm)):.4g} mm exceeds the limit "
                f"2 E Gc / ft^2 = {self.max_element_size_mm():.4g} mm; refine the mesh where the matrix can crack"
            )
        return eps_s

    def damage_derivative(self, kappa: np.ndarray, eps_s: np.ndarray) -> np.ndarray:
        """d d / d kappa = (1 - d) (1 / kappa + 1 / eps_s) on the softening branch (0 below kappa0 or at d_max)."""
        kappa = np.asarray(kappa, dtype=float)
        d = self.damage(kappa, eps_s)
        safe = np.maximum(kappa, self.kappa0)
        dd = (1.0 - d) * (1.0 / safe + 1.0 / eps_s)
        return np.where((kappa > self.kappa0) & (d < self.d_max), dd, 0.0)

    def damage(self, kappa: np.ndarray, eps_s: np.ndarray) -> np.ndarray:
        kappa = np.asarray(kappa, dtype=float)
        k0 = self.kappa0
        safe = np.maximum(kappa, k0)
        d = 1.0 - (k0 / safe) * np.exp(-(safe - k0) / eps_s)
        return np.clip(np.where(kappa > k0, d, 0.0), 0.0, self.d_max)


def crack_band_exponential(e_mpa: float, ft_mpa: float, gc_n_per_mm: float,
                           nonlocal_length_mm: float | None = None) -> CrackBand:
    """Factory for :class:`CrackBand` (validates the inputs).

    ``nonlocal_length_mm`` = l: the equivalent strain is averaged over a Gaussian
    of length l (Pijaudier-Cabot & Bazant 1987, J. Eng. Mech. 113:1512) and the
    softening is regularised by a band of width 2 l instead of the element size.
    Why: the local crack band was not mesh-objective in our matrix-only bend
    test (peak +5 % per halving of h: damage spreads along the tensile face over
    many element rows before it localises, and that diffuse zone scales with h).
    """
    for name, v in (("e_mpa", e_mpa), ("ft_mpa", ft_mpa), ("gc_n_per_mm", gc_n_per_mm)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"crack_band_exponential: {name} = {v!r}; must be > 0")
    law = CrackBand(float(e_mpa), float(ft_mpa), float(gc_n_per_mm),
                    None if nonlocal_length_mm is None else float(nonlocal_length_mm))
    if law.nonlocal_length_mm is not None:
        law.softening_strain(law.band_width_mm())  # raises if the band would snap back
    return law


#: largest number of element pairs the explicit nonlocal matrix may hold (default level: ~1e8)
MAX_NONLOCAL_PAIRS = 1.5e8


def nonlocal_averaging_matrix(centres_mm: np.ndarray, area_mm2: np.ndarray, mask: np.ndarray, length_mm: float):
    """Sparse W with (W e)_i = sum_j A_j g(r_ij) e_j / sum_j A_j g(r_ij), g = exp(-r^2 / (2 l^2)),
    over the elements in ``mask`` (neighbours within 3 l); rows outside ``mask`` are zero.

    Built by a numba cell-list kernel straight into CSR (cells of 3 l; two passes: count, fill):
    the same matrix as all pairs from a k-d tree, 0.3 s instead of 6.6 s for the matrix-only bar
    at the coarse level (measured)."""
    import scipy.sparse as sp

    idx = np.flatnonzero(mask)
    # pairs within 3 l: ~ n * pi (3 l)^2 / mean area; the explicit matrix needs ~12 bytes a pair
    estimate = idx.size * np.pi * 9.0 * length_mm**2 / max(float(np.mean(area_mm2[idx])), 1e-300) if idx.size else 0
    if estimate > MAX_NONLOCAL_PAIRS:
        raise ValueError(
            f"nonlocal averaging: ~{estimate:.3g} element pairs within 3 l = {3 * length_mm:g} mm on this mesh "
            f"(limit {MAX_NONLOCAL_PAIRS:.3g}, about {12 * MAX_NONLOCAL_PAIRS / 1e9:.0f} GB); the 'fine' level is "
            "too fine for the explicit averaging matrix -- use 'coarse' or 'default' (see docs/model-fem.md)")
    n = centres_mm.shape[0]
    if idx.size == 0:
        return sp.csr_matrix((n, n))
    xy = np.ascontiguousarray(centres_mm[idx], dtype=np.float64)
    a = np.ascontiguousarray(area_mm2[idx], dtype=np.float64)
    indptr, cols, vals = _nonlocal_csr(xy, a, float(length_mm))
    rows_ptr = np.zeros(n + 1, dtype=np.int64)
    counts = np.zeros(n, dtype=np.int64)
    counts[idx] = np.diff(indptr)
    rows_ptr[1:] = np.cumsum(counts)
    return sp.csr_matrix((vals, idx[cols], rows_ptr), shape=(n, n))


def _nonlocal_csr(xy, a, length):
    from numba import njit

    global _NONLOCAL_KERNEL
    if _NONLOCAL_KERNEL is None:
        @njit(cache=True)
        def kernel(xy, a, length):
            n = xy.shape[0]
            rc = 3.0 * length
            rc2 = rc * rc
            x0, y0 = xy[:, 0].min(), xy[:, 1].min()
            nx = int((xy[:, 0].max() - x0) / rc) + 1
            ny = int((xy[:, 1].max() - y0) / rc) + 1
            cell = np.empty(n, np.int64)
            for i in range(n):
                cell[i] = int((xy[i, 0] - x0) / rc) * ny + int((xy[i, 1] - y0) / rc)
            order = np.argsort(cell, kind="mergesort")
            start = np.zeros(nx * ny + 1, np.int64)
            for i in range(n):
                start[cell[i] + 1] += 1
            for c in range(nx * ny):
                start[c + 1] += start[c]
            counts = np.zeros(n, np.int64)
            for pas in range(2):
                if pas == 1:
                    indptr = np.zeros(n + 1, np.int64)
                    for i in range(n):
                        indptr[i + 1] = indptr[i] + counts[i]
                    cols = np.empty(indptr[n], np.int64)
                    vals = np.empty(indptr[n], np.float64)
                for i in range(n):
                    cx, cy = cell[i] // ny, cell[i] % ny
                    k = 0
                    if pas == 1:
                        k = indptr[i]
                    norm = 0.0
                    for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                            c = gx * ny + gy
                            for q in range(start[c], start[c + 1]):
                                j = order[q]
                                dx = xy[i, 0] - xy[j, 0]
                                dy = xy[i, 1] - xy[j, 1]
                                r2 = dx * dx + dy * dy
                                if r2 <= rc2:
                                    if pas == 0:
                                        counts[i] += 1
                                    else:
                                        w = a[j] * np.exp(-r2 / (2.0 * length * length))
                                        cols[k] = j
                                        vals[k] = w
                                        norm += w
                                        k += 1
                    if pas == 1:
                        for q in range(indptr[i], indptr[i + 1]):
                            vals[q] /= norm
            return indptr, cols, vals

        _NONLOCAL_KERNEL = kernel
    return _NONLOCAL_KERNEL(xy, a, length)


_NONLOCAL_KERNEL = None


class GridAveraging:
    """The nonlocal average of :func:`nonlocal_averaging_matrix` on a regular background grid, O(n).

    (W e)_i = G[A e](x_i) / G[A](x_i): the element values times their areas (masked elements only)
    are spread onto the nodes of a grid of spacing h_g with bilinear (cloud-in-cell) weights,
    filtered by the separable Gaussian exp(-r^2 / (2 l^2)) truncated at 3 l per axis, and read back
    at the element centres with the same bilinear weights. The kernel is the Gaussian blurred by the
    two bilinear spreads: variance l^2 + h_g^2 / 3 per axis (h_g = l / 5: l_eff = 1.007 l), a square
    instead of a circular truncation at 3 l. Memory and time O(n + grid) whatever the mesh: used
    where the explicit matrix would hold more than :data:`MAX_NONLOCAL_PAIRS` pairs (the fine level;
    docs/model-fem.md gives the measured difference from the explicit matrix).
    """

    def __init__(self, centres_mm, area_mm2, mask, length_mm, spacing_mm=None):
        self.n = centres_mm.shape[0]
        self.idx = np.flatnonzero(mask)
        self.l = float(length_mm)
        self.h = float(spacing_mm) if spacing_mm is not None else self.l / 5.0
        xy = centres_mm[self.idx]
        self.x0 = xy.min(axis=0) - self.h
        g = (xy - self.x0) / self.h
        self.i0 = np.floor(g).astype(np.int64)
        self.fr = g - self.i0
        self.shape = tuple(int(v) for v in self.i0.max(axis=0) + 3)
        self.area = np.asarray(area_mm2, float)[self.idx]
        m = int(np.ceil(3.0 * self.l / self.h))
        r = np.arange(-m, m + 1) * self.h
        self.kernel = np.exp(-r**2 / (2.0 * self.l**2))
        self.norm = self._filter(self.area)

    def _spread(self, v):
        grid = np.zeros(self.shape)
        (ix, iy), (fx, fy) = self.i0.T, self.fr.T
        for dx, wx in ((0, 1.0 - fx), (1, fx)):
            for dy, wy in ((0, 1.0 - fy), (1, fy)):
                np.add.at(grid, (ix + dx, iy + dy), v * wx * wy)
        return grid

    def _gather(self, grid):
        (ix, iy), (fx, fy) = self.i0.T, self.fr.T
        out = np.zeros(ix.size)
        for dx, wx in ((0, 1.0 - fx), (1, fx)):
            for dy, wy in ((0, 1.0 - fy), (1, fy)):
                out += grid[ix + dx, iy + dy] * wx * wy
        return out

    def _filter(self, v):
        from scipy.ndimage import convolve1d

        g = self._spread(v)
        g = convolve1d(g, self.kernel, axis=0, mode="constant")
        g = convolve1d(g, self.kernel, axis=1, mode="constant")
        return self._gather(g)

    def __matmul__(self, e):
        e = np.asarray(e, float)
        out = np.zeros(self.n)
        out[self.idx] = self._filter(self.area * e[self.idx]) / self.norm
        return out


def nonlocal_averaging(centres_mm, area_mm2, mask, length_mm, method: str = "auto"):
    """The averaging operator W (``W @ e``): ``explicit`` (:func:`nonlocal_averaging_matrix`),
    ``grid`` (:class:`GridAveraging`), or ``auto``: explicit while it holds at most
    :data:`MAX_NONLOCAL_PAIRS` pairs, else the grid."""
    if method not in ("auto", "explicit", "grid"):
        raise ValueError(f"nonlocal averaging method = {method!r}: allowed ['auto', 'explicit', 'grid']")
    idx = np.flatnonzero(mask)
    if method == "auto":
        estimate = idx.size * np.pi * 9.0 * length_mm**2 / max(float(np.mean(area_mm2[idx])), 1e-300) if idx.size else 0
        method = "explicit" if estimate <= MAX_NONLOCAL_PAIRS else "grid"
    if method == "grid":
        return GridAveraging(centres_mm, area_mm2, mask, length_mm)
    return nonlocal_averaging_matrix(centres_mm, area_mm2, mask, length_mm)


def at1_length_scale_mm(gc_n_per_mm: float, e_mpa: float, sigma_c_mpa: float) -> float:
    """AT1 phase-field length l = 3 Gc E / (8 sigma_c^2) (Tanne et al. 2018, JMPS 110:80)."""
    return 3.0 * gc_n_per_mm * e_mpa / (8.0 * sigma_c_mpa**2)


# ------------------------------------------------------------------ cohesive
@dataclass(frozen=True)
class BilinearMixedMode:
    """Bilinear mixed-mode cohesive law (Camanho & Davila 2002) with the BK criterion.

    Separations (mm): normal delta_n (> 0 opening), shear delta_s. With one
    penalty stiffness K (N/mm^3) for both modes, onset separations
    d_n0 = N / K and d_s0 = S / K (N, S: normal and shear strength, MPa).
    Mixed-mode ratio B = delta_s^2 / (<delta_n>^2 + delta_s^2); effective
    separation lam = sqrt(<delta_n>^2 + delta_s^2). BK onset and final

        lam0^2 = d_n0^2 + (d_s0^2 - d_n0^2) B^eta                          (CD 2002, eq. 43)
        lamf   = 2 / (K lam0) [G_Ic + (G_IIc - G_Ic) B^eta]                (CD 2002, eq. 50)

    and damage D = lamf (lam - lam0) / (lam (lamf - lam0)), clipped to [0, 1],
    never decreasing (irreversible). Tractions t = (1 - D) K delta, except in
    closure (delta_n < 0), where t_n = K delta_n undamaged: no interpenetration
    beyond the penalty. In pure mode I or II the area under the curve is G_Ic or G_IIc.
    """

    k_n_per_mm3: float
    normal_strength_mpa: float
    shear_strength_mpa: float
    g1c_n_per_mm: float
    g2c_n_per_mm: float
    bk_eta: float = 1.45

    def onset_and_final(self, b: np.ndarray):
        k = self.k_n_per_mm3
        dn0, ds0 = self.normal_strength_mpa / k, self.shear_strength_mpa / k
        bn = np.power(b, self.bk_eta)
        lam0 = np.sqrt(dn0**2 + (ds0**2 - dn0**2) * bn)
        lamf = 2.0 / (k * lam0) * (self.g1c_n_per_mm + (self.g2c_n_per_mm - self.g1c_n_per_mm) * bn)
        return lam0, np.maximum(lamf, lam0 * (1.0 + 1e-9))

    def trial_damage(self, delta_n: np.ndarray, delta_s: np.ndarray) -> np.ndarray:
        dn_pos = np.maximum(delta_n, 0.0)
        lam2 = dn_pos**2 + delta_s**2
        lam = np.sqrt(lam2)
        b = np.divide(delta_s**2, lam2, out=np.zeros_like(lam), where=lam2 > 0)
        lam0, lamf = self.onset_and_final(b)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = lamf * (lam - lam0) / (lam * (lamf - lam0))
        return np.clip(np.where(lam > lam0, d, 0.0), 0.0, 1.0)

    def traction_at_damage(self, delta_n, delta_s, damage):
        """(t_n, t_s, D, kn, ks) at a given damage D (closure undamaged)."""
        d = np.asarray(damage, dtype=float)
        k = self.k_n_per_mm3
        ks = (1.0 - d) * k
        kn = np.where(np.asarray(delta_n) > 0, ks, k)
        return kn * delta_n, ks * delta_s, d, kn, ks

    def traction(self, delta_n, delta_s, damage_old):
        """(t_n, t_s, D, k_n_secant, k_s_secant) at the separations, given the committed damage.

        D = max(damage_old, trial damage); the secant stiffnesses are the
        tangent the solver uses (robust through softening)."""
        delta_n = np.asarray(delta_n, dtype=float)
        delta_s = np.asarray(delta_s, dtype=float)
        d = np.maximum(np.asarray(damage_old, dtype=float), self.trial_damage(delta_n, delta_s))
        k = self.k_n_per_mm3
        ks = (1.0 - d) * k
        kn = np.where(delta_n > 0, ks, k)
        return kn * delta_n, ks * delta_s, d, kn, ks


def bilinear_mixed_mode(k_n_per_mm3, normal_strength_mpa, shear_strength_mpa, g1c_n_per_mm, g2c_n_per_mm,
                        bk_eta=1.45) -> BilinearMixedMode:
    """Factory for :class:`BilinearMixedMode`; BK exponent 1.45 is Camanho & Davila's default."""
    vals = dict(k_n_per_mm3=k_n_per_mm3, normal_strength_mpa=normal_strength_mpa,
                shear_strength_mpa=shear_strength_mpa, g1c_n_per_mm=g1c_n_per_mm, g2c_n_per_mm=g2c_n_per_mm,
                bk_eta=bk_eta)
    for name, v in vals.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"bilinear_mixed_mode: {name} = {v!r}; must be > 0")
    return BilinearMixedMode(**{k: float(v) for k, v in vals.items()})
