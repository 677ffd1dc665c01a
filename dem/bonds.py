"""Bond laws (Potyondy & Cundall 2004, "PC2004", 2D with unit thickness t = 1 m) and the bond kernel.

Every bonded pair (A, B) carries two springs in parallel:

* a **contact** (linear contact model, PC2004 Sec. 2.2.1): normal stiffness
  k_n = E_c * 2 r_min t / (r_A + r_B) [N/m], shear k_s = k_n / (k_n/k_s),
  optionally with a **contact bond** (PC2004 Sec. 2.2.2) that lets it carry
  tension and shear until F_n >= sigma_cb * 2 r_min t or |F_s| >= tau_cb * 2 r_min t.
  Without an intact contact bond it is compression-only with Coulomb slip
  |F_s| <= mu |F_n|.
* a **parallel bond** (PC2004 Sec. 2.2.3, Eqs. 3-8): a beam of radius
  R = lambda * min(r_A, r_B), area A = 2 R t, second moment I = (2/3) R^3 t,
  normal / shear stiffness per area k_n = E_pb / (r_A + r_B), k_s = k_n / (k_n/k_s);
  increments dF_n = k_n A dU_n, dF_s = -k_s A dU_s, dM = -k_n I dtheta;
  breaks when sigma_max = F_n / A + |M| R / I >= sigma_c (tension) or
  tau_max = |F_s| / A >= tau_c (shear).

A parallel bond with a fracture energy G_f > 0 (``pb_fracture_energy_j_m2``) softens instead of breaking
(docs/model-dem.md): its failure index phi = max(sigma_max / sigma_c, tau_max / tau_c), taken on the
undamaged ("effective") forces, sets the history kappa = max phi; past kappa = 1 its forces are the effective
ones times s = 1 - D = (mu_f - kappa) / (kappa (mu_f - 1)) (the normal force only in tension), which is linear
softening in opening from sigma_c at delta_0 = sigma_c / k_n to zero at delta_f = 2 G_f / sigma_c, with
mu_f = delta_f / delta_0 = 2 G_f k_n / sigma_c^2; it breaks at kappa = mu_f. The energy per crack area is then
G_f at any disc size (the law is written in opening, the forces scale with the bond area). A bond with
mu_f <= 1 (G_f = 0, or longer than 2 E_pb G_f / sigma_c^2: the law would snap back) breaks at its peak.
With a plateau fraction psi > 0 (``pb_plateau_fraction``) the same energy G_f is spent partly at constant
stress: s = 1 / kappa (the force stays at its peak) up to mu_y = 1 + psi (mu_f - 1) / 2, then linear
softening to rupture at mu_e = mu_y + (1 - psi) (mu_f - 1); psi = 1 is elastic-perfectly-plastic in loading
up to a limit opening, then a break (docs/model-dem.md, "The plateau").

The normal part uses the total separation gap = d - d0 with d0 the distance at
bonding time (the packing state is stress free); the shear force and the
moment are incremental, kept in the bond's rotating local frame, which in 2D
is a scalar each. Sign convention: F_n > 0 is tension. The force on B is
-F_n n + F_s t with n = (x_B - x_A)/d and t = (-n_y, n_x); torques are
-F_s r_A - M on A and -F_s r_B + M on B, which makes the work of the pair
exactly minus the change of its spring energy
(tests/dem/test_integration.py::test_energy_conserved_without_damping).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .bundles import ADD_I, ADD_J, CROSSING, R_FX, R_FY, R_TA, R_TB, WRITE, BondState
from .params import TABLE_COLUMNS

# columns of the family table, by name (dem.params.TABLE_COLUMNS)
C_EC = TABLE_COLUMNS.index("contact_modulus_pa")
C_KNKS = TABLE_COLUMNS.index("contact_kn_ks")
C_MU = TABLE_COLUMNS.index("friction")
C_PBE = TABLE_COLUMNS.index("pb_modulus_pa")
C_PBKNKS = TABLE_COLUMNS.index("pb_kn_ks")
C_LAM = TABLE_COLUMNS.index("pb_radius_multiplier")
C_PBSIG = TABLE_COLUMNS.index("pb_tensile_pa")
C_PBTAU = TABLE_COLUMNS.index("pb_shear_pa")
C_CBSIG = TABLE_COLUMNS.index("cb_tensile_pa")
C_CBTAU = TABLE_COLUMNS.index("cb_shear_pa")
C_PBGF = TABLE_COLUMNS.index("pb_fracture_energy_j_m2")
C_PBPSI = TABLE_COLUMNS.index("pb_plateau_fraction")
C_SER = TABLE_COLUMNS.index("series_stiffness")

# break modes
MODE_NONE, MODE_PB_TENSION, MODE_PB_SHEAR, MODE_CB_TENSION, MODE_CB_SHEAR = 0, 1, 2, 3, 4
MODE_NAMES = {MODE_PB_TENSION: "pb_tension", MODE_PB_SHEAR: "pb_shear",
              MODE_CB_TENSION: "cb_tension", MODE_CB_SHEAR: "cb_shear"}


# ----------------------------------------------------------------- one-bond entry points
@njit(cache=True)
def contact_stiffness(ra, rb, e_c, kn_ks):
    """Linear contact stiffnesses (N/m): k_n = E_c 2 r_min t / (r_A + r_B), k_s = k_n / ratio."""
    kn = e_c * 2.0 * min(ra, rb) / (ra + rb)
    return kn, kn / kn_ks


@njit(cache=True, inline="always")
def series_modulus(e, e_dia, series, ra, rb, fa, fb):
    """The modulus (Pa) the stiffness laws (:func:`contact_stiffness`, :func:`parallel_bond_geometry`) take for a
    pair with ends of particle families fa, fb (0 matrix, 1 diamond), of a family whose series_stiffness is
    ``series``. Where it is 1 and the ends differ, the two halves act in series, each over its own radius with
    its own material's modulus (two rods in series, 1 / k = L_1 / (E_1 A) + L_2 / (E_2 A)):

        E' / (r_A + r_B) = 1 / (r_m / E + r_d / E_dia),

    r_m, r_d the matrix and diamond discs' radii, E this family's modulus, E_dia the diamond family's. Else E.
    Scalars only, so the contact loops call it per pair (dem.contacts._contact_pass)."""
    if series == 0.0 or fa == fb:
        return e
    rm = ra if fa == 0 else rb
    rd = rb if fa == 0 else ra
    return (ra + rb) / (rm / e + rd / e_dia)


@njit(cache=True, inline="always")
def pair_moduli(table, f, ra, rb, fa, fb):
    """(E_c, E_pb) of a pair of family f whose ends have particle families fa, fb (:func:`series_modulus`)."""
    ser = table[f, C_SER]
    return (series_modulus(table[f, C_EC], table[1, C_EC], ser, ra, rb, fa, fb),
            series_modulus(table[f, C_PBE], table[1, C_PBE], ser, ra, rb, fa, fb))


@njit(cache=True)
def parallel_bond_geometry(ra, rb, lam, e_pb, kn_ks):
    """(area, inertia, radius, k_n, k_s) of a parallel bond, PC2004 Eqs. 3-4, 2D, t = 1 m.

    area m^2, inertia m^4, radius m, stiffness per area N/m^3."""
    rad = lam * min(ra, rb)
    area = 2.0 * rad
    inertia = 2.0 / 3.0 * rad**3
    kn = e_pb / (ra + rb)
    return area, inertia, rad, kn, kn / kn_ks


@njit(cache=True)
def parallel_bond_force(kn, ks, area, inertia, gap, fs_old, m_old, dus, dtheta):
    """Parallel-bond force and moment, PC2004 Eq. 5-6 (normal as total, shear and moment incremental).

    gap = d - d0 (m, > 0 opens the bond); dus relative tangential displacement
    increment (m); dtheta relative rotation increment theta_B - theta_A (rad).
    Returns (F_n tension > 0, F_s, M on B) in N and N m per m of thickness."""
    fn = kn * area * gap
    fs = fs_old - ks * area * dus
    m = m_old - kn * inertia * dtheta
    return fn, fs, m


@njit(cache=True)
def parallel_bond_stress(fn, fs, m, area, inertia, rad):
    """Largest tensile and shear stress in the bond, PC2004 Eq. 7: (sigma_max, tau_max) in Pa."""
    return fn / area + abs(m) * rad / inertia, abs(fs) / area


@njit(cache=True)
def contact_force(kn, ks, mu, gap, fs_old, dus, bonded):
    """Linear contact (PC2004 Sec. 2.2.1) with or without a contact bond.

    gap = d - d0 (m; < 0 is overlap). Bonded: a linear spring in tension and
    shear. Unbonded: F_n = min(k_n gap, 0) (compression only) and Coulomb
    slip |F_s| <= mu |F_n|. Returns (F_n tension > 0, F_s, slipped)."""
    fn = kn * gap
    fs = fs_old - ks * dus
    slipped = False
    if not bonded:
        # written as min / max (selects, no branches): whether a bond's contact is in tension or
        # slipping is a coin toss for the branch predictor, and every bond of a parameter set
        # without contact bonds takes this path each step (measured: 7-8 ns a bond). The same
        # values as "if fn > 0: fn = 0; if |fs| > cap: fs = copysign(cap, fs)" (up to the sign
        # of a zero force).
        fn = min(fn, 0.0)
        cap = -mu * fn
        slipped = abs(fs) > cap
        fs = min(max(fs, -cap), cap)
    return fn, fs, slipped


@njit(cache=True, error_model="numpy")
def pair_kinematics(xa, ya, xb, yb, vxa, vya, vxb, vyb, wa, wb, ra, rb, dt):
    """Unit normal n = (x_B - x_A)/d, distance d, shear and rotation increments over dt.

    No zero test before the divisions (error_model "numpy"): two discs at zero distance give a
    non-finite normal, and the engine's check after the chunk stops the run with DemInstabilityError
    (tests/dem/test_integration.py), on every path that calls this (the one-thread bond pass, the
    reference step, the contacts).

    dus = [(v_B - v_A) . t - (w_A r_A + w_B r_B)] dt,  dtheta = (w_B - w_A) dt."""
    dx = xb - xa
    dy = yb - ya
    d = math.sqrt(dx * dx + dy * dy)
    nx = dx / d
    ny = dy / d
    vt = (vxb - vxa) * (-ny) + (vyb - vya) * nx - (wa * ra + wb * rb)
    return d, nx, ny, vt * dt, (wb - wa) * dt


# ----------------------------------------------------------------- the bond law, once
@njit(cache=True)
def pb_ductility(gf, knb, sigma_c):
    """mu_f = delta_f / delta_0 = 2 G_f k_n / sigma_c^2 of a parallel bond (dimensionless): its opening at
    rupture delta_f = 2 G_f / sigma_c over its opening at the peak delta_0 = sigma_c / k_n (k_n = E_pb / (r_A +
    r_B), N/m^3; G_f J/m^2; sigma_c Pa). mu_f <= 1: no softening branch (brittle; docs/model-dem.md)."""
    return 2.0 * gf * knb / (sigma_c * sigma_c)


@njit(cache=True)
def pb_secant(kap, muf):
    """s = 1 - D, the fraction of the effective forces a softening bond carries at history kappa (max of
    its failure index): 1 up to kappa = 1, then (mu_f - kappa) / (kappa (mu_f - 1)), which makes the
    normal stress sigma_c (mu_f - kappa) / (mu_f - 1) in pure tension: linear in opening, zero at mu_f."""
    if kap <= 1.0:
        return 1.0
    return (muf - kap) / (kap * (muf - 1.0))


@njit(cache=True)
def pb_plateau_limits(muf, psi):
    """(mu_y, mu_e): the failure index at the end of the plateau and at rupture of a bond of ductility mu_f
    (:func:`pb_ductility`, > 1) and plateau fraction psi (0-1): mu_y = 1 + psi (mu_f - 1) / 2,
    mu_e = mu_y + (1 - psi) (mu_f - 1), so that the work per bond area to rupture in pure tension is
    sigma_c delta_0 mu_f / 2 = G_f for every psi. psi = 0 gives (1, mu_f) exactly: the linear softening."""
    if psi == 0.0:
        return 1.0, muf
    muy = 1.0 + 0.5 * psi * (muf - 1.0)
    return muy, muy + (1.0 - psi) * (muf - 1.0)


@njit(cache=True)
def pb_secant_plateau(kap, muy, mue):
    """s = 1 - D at history kappa of a bond with a plateau (:func:`pb_plateau_limits`): 1 up to kappa = 1, 1 /
    kappa up to mu_y (the stress stays at the strength), then (mu_e - kappa) / (kappa (mu_e - mu_y)) (linear
    softening in opening to zero at mu_e). With mu_y = 1, mu_e = mu_f it is :func:`pb_secant`, operation for
    operation."""
    if kap <= 1.0:
        return 1.0
    if kap <= muy:
        return 1.0 / kap
    return (mue - kap) / (kap * (mue - muy))


@njit(cache=True, inline="always", error_model="numpy")     # no zero tests, as bond_pass (below)
def bond_law(d, nx, ny, dus, dth, ra, rb, d0, kn, knb,
             knks, mu, cbsig, cbtau, lam, pbknks, pbsig, pbtau, pbgf, pbpsi, pb, bonded, cfs0, pbfs0, pbm0,
             kap0):
    """One bond's step on scalars: the only definition of the bond law (module docstring), which every
    pass inlines (the reference :func:`bond_update`, and :func:`_bond_pass`, the bond loop of the one-thread
    and the threads' steps). Scalars in and out, so a serial loop that inlines it pays no reference counting;
    fewer than 31 of them, or CPython passes them as a tuple (a call with *args), which numba cannot inline.

    d, nx, ny, dus, dth: the pair's kinematics (:func:`pair_kinematics`); ra, rb the radii (m);
    d0, kn, knb: the bond's distance at bonding (m), its contact's normal stiffness (N/m) and its parallel
    bond's per area (N/m^3) (:func:`bond_constants`); knks ... pbgf: the family's table values (contact
    kn/ks, friction, contact-bond strengths Pa, lambda, parallel-bond kn/ks, strengths Pa, fracture energy
    J/m^2, plateau fraction). pb, bonded: whether the parallel bond and the contact bond are intact before the step;
    cfs0:
    the contact's shear force (N/m), pbfs0, pbm0: the parallel bond's effective (undamaged) shear force and
    moment, kap0: its damage history (max failure index so far), all before the step.

    Returns (F_x on B, F_y on B, torque on A, torque on B, contact shear force, parallel bond intact,
    contact bond intact, parallel bond effective shear force, effective moment, damage history, break
    mode of the last part that broke (MODE_NONE if none), energy released by the contact bond breaking,
    by the parallel bond softening or breaking (J/m), whether the bond stopped carrying tension this step,
    n_x, n_y)."""
    gap = d - d0
    had_tension = pb or bonded
    mode = 0
    rel_cb = 0.0
    rel_pb = 0.0
    # x / 1.0 == x exactly: skip the division when the ratio is 1 (it is in every parameter
    # file so far), bit-identical either way
    ks = kn if knks == 1.0 else kn / knks
    fnc, fsc, slipped = contact_force(kn, ks, mu, gap, cfs0, dus, bonded)
    if bonded:
        a_cb = 2.0 * min(ra, rb)
        if fnc >= cbsig * a_cb or abs(fsc) >= cbtau * a_cb:
            mode = MODE_CB_TENSION if fnc >= cbsig * a_cb else MODE_CB_SHEAR
            e_before = 0.5 * fnc * fnc / kn + 0.5 * fsc * fsc / ks
            bonded = False
            fnc, fsc, slipped = contact_force(kn, ks, mu, gap, cfs0, dus, False)
            rel_cb = e_before - (0.5 * fnc * fnc / kn + 0.5 * fsc * fsc / ks)
    fnp = 0.0
    fsp = 0.0
    mp = 0.0
    pbfs = pbfs0
    pbm = pbm0
    kap = kap0
    if pb:
        # PC2004 Eqs. 3-7: area, inertia, radius (the expressions of parallel_bond_geometry); the effective
        # forces: normal total, shear and moment incremental
        rad = lam * min(ra, rb)
        area = 2.0 * rad
        inertia = 2.0 / 3.0 * rad**3
        kna = knb * area
        ksa = (knb if pbknks == 1.0 else knb / pbknks) * area
        kni = knb * inertia
        fnp = kna * gap
        fsp = pbfs0 - ksa * dus
        mp = pbm0 - kni * dth
        sig = fnp / area + abs(mp) * rad / inertia
        tau = abs(fsp) / area
        muf = pb_ductility(pbgf, knb, pbsig) if pbgf > 0.0 else 0.0
        if muf <= 1.0:
            # brittle (PC2004): breaks at its strength, releasing all its spring energy
            if sig >= pbsig or tau >= pbtau:
                mode = MODE_PB_TENSION if sig >= pbsig else MODE_PB_SHEAR
                rel_pb = 0.5 * fnp * fnp / kna + 0.5 * fsp * fsp / ksa + 0.5 * mp * mp / kni
                pb = False
                fnp = 0.0
                fsp = 0.0
                mp = 0.0
            pbfs = fsp
            pbm = mp
        else:
            # softening (docs/model-dem.md): damage history kappa = max failure index
            phi_n = sig / pbsig
            phi_s = tau / pbtau
            phi = max(phi_n, phi_s)
            if phi > kap:
                kap = phi
            # the plateau (docs/model-dem.md): s = 1 / kappa up to mu_y, rupture at mu_e; psi = 0: (1, mu_f)
            muy, mue = pb_plateau_limits(muf, pbpsi)
            s_old = pb_secant_plateau(kap0, muy, mue)
            # the effective energy damage acts on: shear, moment, and the normal spring in tension only (a
            # closed crack carries compression whole)
            e_c = 0.5 * fnp * fnp / kna if fnp < 0.0 else 0.0
            y = 0.5 * fsp * fsp / ksa + 0.5 * mp * mp / kni + (0.5 * fnp * fnp / kna if fnp > 0.0 else 0.0)
            if kap >= mue:
                mode = MODE_PB_TENSION if phi_n >= phi_s else MODE_PB_SHEAR
                rel_pb = s_old * y + e_c
                pb = False
                fnp = 0.0
                fsp = 0.0
                mp = 0.0
                pbfs = 0.0
                pbm = 0.0
            else:
                pbfs = fsp
                pbm = mp
                if kap > 1.0:
                    sec = pb_secant_plateau(kap, muy, mue)
                    rel_pb = (s_old - sec) * y
                    fsp = sec * fsp
                    mp = sec * mp
                    if fnp > 0.0:
                        fnp = sec * fnp
    fn = fnc + fnp
    fs = fsc + fsp
    # force on B: -F_n n + F_s t, t = (-n_y, n_x)
    return (-fn * nx - fs * ny, -fn * ny + fs * nx, -fs * ra - mp, -fs * rb + mp, fsc, pb, bonded, pbfs, pbm, kap,
            mode, rel_cb, rel_pb, had_tension and not pb and not bonded, nx, ny)


# ----------------------------------------------------------------- kernel over all bonds
@njit(cache=True)
def bond_update(b, x, v, w, r, pfam, bi, bj, bfam, bd0, table, dt, step, st):
    """Update bond b's state ``st`` (dem.bundles.BondState) by :func:`bond_law` (break what fails); return
    (F_x, F_y on j, torque on i, torque on j). The stiffnesses by the one-bond entry points (the expressions of
    :func:`bond_constants`)."""
    i = bi[b]
    j = bj[b]
    ra = r[i]
    rb = r[j]
    f = bfam[b]
    ec, epb = pair_moduli(table, f, ra, rb, pfam[i], pfam[j])
    kn, ks = contact_stiffness(ra, rb, ec, table[f, C_KNKS])
    area, inertia, rad, knb, ksb = parallel_bond_geometry(ra, rb, table[f, C_LAM], epb, table[f, C_PBKNKS])
    pb0 = st.pb_ok[b] == 1
    cb0 = st.cb_ok[b] == 1
    d, nx, ny, dus, dth = pair_kinematics(x[i, 0], x[i, 1], x[j, 0], x[j, 1], v[i, 0], v[i, 1], v[j, 0], v[j, 1],
                                          w[i], w[j], ra, rb, dt)
    (fx, fy, ta, tb, cfs_n, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, nx, ny) = bond_law(
        d, nx, ny, dus, dth, ra, rb, bd0[b], kn, knb, table[f, C_KNKS], table[f, C_MU], table[f, C_CBSIG],
        table[f, C_CBTAU], table[f, C_LAM],
        table[f, C_PBKNKS], table[f, C_PBSIG], table[f, C_PBTAU], table[f, C_PBGF], table[f, C_PBPSI], pb0, cb0,
        st.c_fs[b], st.pb_fs[b], st.pb_m[b], st.pb_kap[b])
    store_bond(st, b, cfs_n, pb0, cb0, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, step,
               x[i, 0], x[i, 1], ra, nx, ny)
    return fx, fy, ta, tb


@njit(cache=True, inline="always")
def store_bond(st, b, cfs_n, pb0, cb0, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, step, xa, ya, ra,
               nx, ny):
    """Write bond b's new state into ``st`` (dem.bundles.BondState) from :func:`bond_law`'s results: the
    reference step's write-back (the fast steps write the same, in the same order, in :func:`_bond_pass`'s
    loop). pb0, cb0: its parts intact before the step; the break point
    (xa + nx ra, ya + ny ra) is on A's surface towards B (xa, ya, ra: A's position and radius, (nx, ny) the
    unit normal from A to B). The released energy is added contact bond first, then parallel bond."""
    st.c_fs[b] = cfs_n
    if pb0:
        st.pb_fs[b] = pbfs
        st.pb_m[b] = pbm
        st.pb_kap[b] = kap
    if cb0 and not cb_n:
        st.cb_ok[b] = 0
        st.released[b] += rel_cb
    if rel_pb != 0.0:
        st.released[b] += rel_pb
    if pb0 and not pb_n:
        st.pb_ok[b] = 0
    if broke:
        st.brk_step[b] = step
        st.brk_mode[b] = mode
        st.brk_xy[b, 0] = xa + nx * ra
        st.brk_xy[b, 1] = ya + ny * ra


@njit(cache=True, parallel=True)
def bond_forces(x, v, w, r, pfam, bi, bj, bfam, bd0, pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, table, dt, step,
                bforce, btorque, brk_step, brk_mode, brk_xy, released):
    """All bonds in parallel; bforce[b] is the force on bj[b] (minus it on bi[b]),
    btorque[b] the torques on bi[b], bj[b]. ``released[b]`` accumulates the spring
    energy lost when a bond part softens or breaks (J per m). Particles then :func:`gather`."""
    st = BondState(pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, brk_step, brk_mode, brk_xy, released)
    for b in prange(bi.shape[0]):
        fx, fy, ti, tj = bond_update(b, x, v, w, r, pfam, bi, bj, bfam, bd0, table, dt, step, st)
        bforce[b, 0] = fx
        bforce[b, 1] = fy
        btorque[b, 0] = ti
        btorque[b, 1] = tj


@njit(cache=True)
def bond_strain_energy(x, r, pfam, bi, bj, bfam, bd0, pb_ok, cb_ok, pb_fs, pb_m, pb_kap, c_fs, table):
    """Elastic energy stored in all bonds (J per m of thickness); a softened parallel bond holds the
    fraction s = 1 - D (:func:`pb_secant_plateau`) of its effective energy, its normal spring in compression whole."""
    e = 0.0
    for b in range(bi.shape[0]):
        i = bi[b]
        j = bj[b]
        f = bfam[b]
        d = math.sqrt((x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2)
        gap = d - bd0[b]
        ec, epb = pair_moduli(table, f, r[i], r[j], pfam[i], pfam[j])
        kn, ks = contact_stiffness(r[i], r[j], ec, table[f, C_KNKS])
        if cb_ok[b] == 1 or gap < 0.0:
            e += 0.5 * kn * gap * gap
        e += 0.5 * c_fs[b] ** 2 / ks
        if pb_ok[b] == 1:
            area, inertia, rad, knb, ksb = parallel_bond_geometry(r[i], r[j], table[f, C_LAM], epb,
                                                                  table[f, C_PBKNKS])
            e_n = 0.5 * knb * area * gap * gap
            e_sm = 0.5 * pb_fs[b] ** 2 / (ksb * area) + 0.5 * pb_m[b] ** 2 / (knb * inertia)
            sec = 1.0
            if table[f, C_PBGF] > 0.0 and pb_kap[b] > 1.0:
                muy, mue = pb_plateau_limits(pb_ductility(table[f, C_PBGF], knb, table[f, C_PBSIG]), table[f, C_PBPSI])
                sec = pb_secant_plateau(pb_kap[b], muy, mue)
            e += (e_n * sec if gap > 0.0 else e_n) + sec * e_sm
    return e


def particle_csr(n: int, pi: np.ndarray, pj: np.ndarray):
    """Per-particle lists of pair indices: (ptr (n+1), pair index, side 0 = i / 1 = j)."""
    m = pi.shape[0]
    owner = np.concatenate((pi, pj)).astype(np.int64)
    pair = np.concatenate((np.arange(m), np.arange(m))).astype(np.int64)
    side = np.concatenate((np.zeros(m, np.int64), np.ones(m, np.int64)))
    # by owner, then by pair index: a particle's pairs in increasing pair order whatever its side,
    # which is the order a serial loop over pairs that adds straight into the particles meets them
    # (so the scatter of the one-thread step and this gather sum alike, bit for bit)
    order = np.lexsort((pair, owner))
    ptr = np.zeros(n + 1, np.int64)
    np.add.at(ptr, owner + 1, 1)
    return np.cumsum(ptr), pair[order], side[order]


@njit(cache=True, parallel=True)
def gather(n, ptr, pair, side, pforce, ptorque, f, tq, add):
    """Sum each particle's pair forces and torques into f, tq (add) or overwrite them (not add);
    no write races: one particle per thread."""
    for p in prange(n):
        fx = 0.0
        fy = 0.0
        t = 0.0
        for k in range(ptr[p], ptr[p + 1]):
            b = pair[k]
            if side[k] == 1:
                fx += pforce[b, 0]
                fy += pforce[b, 1]
                t += ptorque[b, 1]
            else:
                fx -= pforce[b, 0]
                fy -= pforce[b, 1]
                t += ptorque[b, 0]
        if add:
            f[p, 0] += fx
            f[p, 1] += fy
            tq[p] += t
        else:
            f[p, 0] = fx
            f[p, 1] = fy
            tq[p] = t


# ----------------------------------------------------------------- the fast path (dem.integrate.advance)
# The kernels above are the reference (and what the unit tests drive bond by bond). The time
# step uses the ones below: the same arithmetic, operation for operation (results are
# bit-identical, tests/dem/test_kernels_equivalence.py), with what does not change during a run
# computed once per bond (d0 and the two stiffnesses that need a division by r_A + r_B; the shear
# ones are one more division each, cheaper than streaming them from memory), narrower index
# types. Every pass steps a bond by the one law on scalars (:func:`bond_law`): the one-thread pass
# (:func:`_bond_pass`), and the threads' step (dem.owned), which hands its long runs of inner bonds to
# that pass and computes the rest (the crossing bonds among them) itself.
K_D0, K_KN, K_KNB = range(3)


def twin(pyfunc):
    """(serial, parallel) numba versions of one Python function, each with its own cache entry."""
    import types

    from numba import njit as _njit
    ser = _njit(cache=True)(pyfunc)
    cp = types.FunctionType(pyfunc.__code__, pyfunc.__globals__, pyfunc.__name__ + "_par", pyfunc.__defaults__,
                            pyfunc.__closure__)
    cp.__qualname__ = pyfunc.__qualname__ + "_par"
    cp.__doc__ = pyfunc.__doc__
    return ser, _njit(cache=True, parallel=True)(cp)


@njit(cache=True)
def bond_constants(r, pfam, bi, bj, bfam, bd0, table):
    """Per-bond constants (nb, 3): d0, k_n of the contact (N/m), k_n of the parallel bond (N/m^3),
    made by the same expressions as :func:`bond_update` (so everything derived is bit-identical).

    Measured: storing all six stiffness products (48 B a bond) was faster at 40k bonds but slower
    at 150k, where the pass is memory-bound; three (24 B) is the compromise."""
    nb = bi.shape[0]
    out = np.empty((nb, 3))
    for b in range(nb):
        i = bi[b]
        j = bj[b]
        f = bfam[b]
        ec, epb = pair_moduli(table, f, r[i], r[j], pfam[i], pfam[j])
        kn, ks = contact_stiffness(r[i], r[j], ec, table[f, C_KNKS])
        area, inertia, rad, knb, ksb = parallel_bond_geometry(r[i], r[j], table[f, C_LAM], epb, table[f, C_PBKNKS])
        out[b, K_D0] = bd0[b]
        out[b, K_KN] = kn
        out[b, K_KNB] = knb
    return out




def _bond_pass(x, v, w, r, pf, ptq, bonds, st, table, dt, step, rows, ent, g, rb):
    """The bond loop of both fast steps: bonds by :func:`bond_law`, each one's new state written back (the
    fast steps' only write-back; the reference step's is :func:`store_bond`, the same writes in the same
    order), its row stored and its force added into its ends as it goes, in increasing bond order: the same
    sums, in the same order, as :func:`gather` over the bond CSR (:func:`particle_csr`), so bit-identical,
    without the gather's second, indirect pass.

    ``bonds``, ``st``: dem.bundles.Bonds and BondState. On flat views of the positions, velocities and forces
    (x, v, pf of length 2n: x[2p], x[2p + 1]) and flat per-bond constants (bonds.bk[3b + K_D0],
    :func:`bond_constants`): a 2D index multiplies by the run-time row length, a flat one shifts.
    bonds.bft[b] = the bond's row (columns dem.bundles.R_*), written only if ``rows`` (the steps ask for it on
    the last step of a chunk only: nothing reads the rows within a chunk, and the 32-byte store per bond and
    step is a tenth of the pass's memory traffic).

    ``ent`` None: every bond, each added into both ends (the one-thread step, and a run of a thread's inner
    bonds). Otherwise (e0, e1, idx, flag): a thread's bond entries e0:e1 (dem.owned.pair_lists; flags
    dem.bundles.ADD_I ...), a crossing bond read from the copies ``g`` (dem.bundles.Copies, buffer rb) and,
    when the entry writes, its next copy written into buffer 1 - rb. numba compiles the two apart and drops
    the other's branches (``ent is None`` on an argument), so the one-thread loop carries no flag tests.

    The write-back is written out here, not called: a serial numba loop that calls or inlines a function
    taking arrays (or a bundle) pays their reference counting at every bond (1.4-4.4 x the pass's time,
    measured on the coarse segment)."""
    bi = bonds.bi
    bj = bonds.bj
    bfam = bonds.bfam
    bk = bonds.bk
    bft = bonds.bft
    pb_ok = st.pb_ok
    cb_ok = st.cb_ok
    pb_fs = st.pb_fs
    pb_m = st.pb_m
    pb_kap = st.pb_kap
    c_fs = st.c_fs
    brk_step = st.brk_step
    brk_mode = st.brk_mode
    brk_xy = st.brk_xy
    released = st.released
    if ent is None:
        lo = 0
        hi = bi.shape[0]
    else:
        lo = ent[0]
        hi = ent[1]
        idx = ent[2]
        flag = ent[3]
    for e in range(lo, hi):
        if ent is None:
            b = e
            fl = ADD_I | ADD_J | WRITE
        else:
            b = idx[e]
            fl = flag[e]
        i = bi[b]
        j = bj[b]
        ra = r[i]
        rb_ = r[j]
        i2 = 2 * i
        j2 = 2 * j
        b3 = 3 * b
        f = bfam[b]
        if fl & CROSSING:
            xa = g.x[rb, i, 0]
            ya = g.x[rb, i, 1]
            xb = g.x[rb, j, 0]
            yb = g.x[rb, j, 1]
            vxa = g.v[rb, i, 0]
            vya = g.v[rb, i, 1]
            vxb = g.v[rb, j, 0]
            vyb = g.v[rb, j, 1]
            wa = g.w[rb, i]
            wb = g.w[rb, j]
            pb0 = g.pb_ok[rb, b] == 1
            cb0 = g.cb_ok[rb, b] == 1
            cfs0 = g.c_fs[rb, b]
            pbfs0 = g.pb_fs[rb, b]
            pbm0 = g.pb_m[rb, b]
            kap0 = g.pb_kap[rb, b]
        else:
            xa = x[i2]
            ya = x[i2 + 1]
            xb = x[j2]
            yb = x[j2 + 1]
            vxa = v[i2]
            vya = v[i2 + 1]
            vxb = v[j2]
            vyb = v[j2 + 1]
            wa = w[i]
            wb = w[j]
            pb0 = pb_ok[b] == 1
            cb0 = cb_ok[b] == 1
            cfs0 = c_fs[b]
            pbfs0 = pb_fs[b]
            pbm0 = pb_m[b]
            kap0 = pb_kap[b]
        d, nx, ny, dus, dth = pair_kinematics(xa, ya, xb, yb, vxa, vya, vxb, vyb, wa, wb, ra, rb_, dt)
        (fx, fy, ta, tb, cfs_n, pb_n, cb_n, pbfs, pbm, kap, mode, rel_cb, rel_pb, broke, nx, ny) = bond_law(
            d, nx, ny, dus, dth, ra, rb_, bk[b3 + K_D0], bk[b3 + K_KN], bk[b3 + K_KNB], table[f, C_KNKS],
            table[f, C_MU], table[f, C_CBSIG], table[f, C_CBTAU], table[f, C_LAM], table[f, C_PBKNKS],
            table[f, C_PBSIG], table[f, C_PBTAU], table[f, C_PBGF], table[f, C_PBPSI], pb0, cb0, cfs0, pbfs0, pbm0,
            kap0)
        if fl & WRITE:
            c_fs[b] = cfs_n
            if pb0:
                pb_fs[b] = pbfs
                pb_m[b] = pbm
                pb_kap[b] = kap
            if cb0 and not cb_n:
                cb_ok[b] = 0
                released[b] += rel_cb
            if rel_pb != 0.0:
                released[b] += rel_pb
            if pb0 and not pb_n:
                pb_ok[b] = 0
            if broke:
                brk_step[b] = step
                brk_mode[b] = mode
                brk_xy[b, 0] = xa + nx * ra
                brk_xy[b, 1] = ya + ny * ra
            if rows:
                bft[b, R_FX] = fx
                bft[b, R_FY] = fy
                bft[b, R_TA] = ta
                bft[b, R_TB] = tb
            if fl & CROSSING:
                # the next step's copy of the crossing bond's state
                copy_bond(b, 1 - rb, st, g)
        if fl & ADD_I:
            pf[i2] -= fx
            pf[i2 + 1] -= fy
            ptq[i] += ta
        if fl & ADD_J:
            pf[j2] += fx
            pf[j2 + 1] += fy
            ptq[j] += tb


@njit(cache=True, inline="always")
def copy_bond(b, buf, st, g):
    """Buffer ``buf`` of bond b's copy = its state (st: dem.bundles.BondState, g: dem.bundles.Copies)."""
    g.pb_ok[buf, b] = st.pb_ok[b]
    g.cb_ok[buf, b] = st.cb_ok[b]
    g.pb_fs[buf, b] = st.pb_fs[b]
    g.pb_m[buf, b] = st.pb_m[b]
    g.pb_kap[buf, b] = st.pb_kap[b]
    g.c_fs[buf, b] = st.c_fs[b]


#: serial only: the threads' step calls it per thread (dem.owned), so no parallel twin
#: error_model="numpy": no zero test before each of the pass's divisions (numba's default puts one
#: there to raise ZeroDivisionError). Two bonded discs at zero distance give non-finite forces, and the
#: engine's check after the chunk stops the run with DemInstabilityError (tests/dem/test_integration.py).
bond_pass = njit(cache=True, error_model="numpy")(_bond_pass)
