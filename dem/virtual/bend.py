"""Three-point bending (ISO 3325 set-up of the paper): TRS, stiffness, crack path.

Rigid cylindrical pins (radius ``specimen.pin_radius_mm``): two supports
under the tensile face at x = 2.5 and 27.5 mm and the loading pin on top at
midspan, driven down at ``velocity_m_s`` after a linear velocity ramp of
``ramp_s``. The run stops once the force has stayed below ``drop_fraction``
of its peak for ``confirm_s`` and at least as many bonds have broken as
there are disc layers in half the height (a crack, not a start-up
oscillation, a ringing after a burst of breaks, or local damage) (or raises
no error but reports no TRS if ``max_travel_mm`` is reached first).

The bar rests free on its pins, so it bounces on them: the pin force rings
with a period of about 70 us (measured on the coarse bar, 17-18 records of
200 steps) and +-20 % of the force at the start with the earlier 0.1 ms
ramp. Hence a ramp of several periods (0.5 ms) and the ``confirm_s`` hold:
with a single record below 70 % of the peak the 50 % segment of Table 5
stopped on a ringing dip at 454 MPa, 0.6 mm before its real failure.

TRS = 3 F L / (2 b h^2) with F / b the peak line force (Specimen.trs_from_line_force_mpa).

Stiffness, two definitions (the record's ``stiffness_n_per_mm`` is the first):

* ``load_pin_travel``: force against the loading pin's travel (what a crosshead reads);
* ``midspan_gauge``: force against the midspan deflection of the bottom face
  relative to the bottom face over the supports (discs within one mean
  diameter of the face and 0.5 mm of x), in ``extra``.

Both are least-squares slopes between 10 % and 40 % of the peak force
(:func:`dem.virtual.common.initial_slope`). Forces in the record are 3D
equivalents: line force (N/mm) x ``specimen.thickness_mm``. ``extra`` also
holds the apparent (Euler-Bernoulli) flexural modulus of each,
E_app = k L^3 / (48 I) = k L^3 / (4 b h^3) (:func:`apparent_modulus_gpa`),
the formula the FEM calibration and the lab use on the pin travel.

Pin contact: the pins are rigid (hardened steel, E ~ 210 GPa, 15 x the
matrix's 13.8 GPa) and frictionless; each disc touching a pin feels the
linear wall spring F_n = k_w u, u the overlap, k_w = 2 E_c t [N/m]
(dem.engine.Simulation._add_wall): the disc "connector" of the linear
contact model, k = E A / L with A = 2 r t and L = r, the disc's own half
length in series with a rigid pin (the disc-disc contact has L = r_A + r_B,
k = E_c 2 r_min t / (r_A + r_B); PC2004 Sec. 2.2.1, Itasca's deformability
method). The pin compliance is not in this spring: raising k_w ten-fold
changed the matrix bar's pin-travel stiffness by +0.6 % (7235 -> 7282 N/mm). What the pin travel adds over the midspan gauge is the
through-thickness squash and the discrete contact of a few surface discs
under the loading pin, which a rigid cylinder on a continuum has too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checkpoint import resume, tick
from .common import MM, broken_bond_table, crack_path_mm, debonded_grains, initial_slope


@dataclass
class BendProtocol:
    velocity_m_s: float = 0.25  # halving it moves the peak 1.6 %; at 0.5 m/s 4.9 % (docs/model-dem.md, Loading rate)
    ramp_s: float = 5e-4
    drop_fraction: float = 0.7
    confirm_s: float = 1e-4    # the force must stay below drop_fraction x peak this long (> one ringing period)
    max_travel_mm: float = 6.0
    record_every: int = 200
    frames: int = 20           # VTK frames over the run (if a frame callback is given)
    slow_factor: float = 1.0   # pin speed after the first matrix bond breaks, fraction of velocity_m_s
    slow_ramp_s: float = 2e-5  # linear change of speed to slow_factor x velocity over this time
    # alpha of the local damping during the test; lower alpha passed the rate check at 0.5 m/s but made
    # the peak depend on the ramp by 3-4 % (docs/model-dem.md, Loading rate), so 0.7 stays
    local_damping: float = 0.7
    # rotational density scaling of the discs (dem.engine.Simulation): x1.44 / x1.25 timestep on the coarse
    # bar / segment at 3, stiffness within 0.4 %, but the bar's peak +4.1 % (docs/model-dem.md, Loading rate): off
    inertia_scale: float = 1.0

    def __post_init__(self):
        checks = {"velocity_m_s": (self.velocity_m_s > 0, "> 0"), "ramp_s": (self.ramp_s > 0, "> 0"),
                  "drop_fraction": (0 < self.drop_fraction < 1, "0 < f < 1"),
                  "confirm_s": (self.confirm_s >= 0, ">= 0"),
                  "max_travel_mm": (self.max_travel_mm > 0, "> 0"),
                  "record_every": (isinstance(self.record_every, int) and self.record_every >= 1, "an integer >= 1"),
                  "frames": (isinstance(self.frames, int) and self.frames >= 0, "an integer >= 0"),
                  "slow_factor": (0 < self.slow_factor <= 1, "0 < f <= 1"),
                  "slow_ramp_s": (self.slow_ramp_s > 0, "> 0"),
                  "local_damping": (0 <= self.local_damping < 1, "0 <= alpha < 1"),
                  "inertia_scale": (self.inertia_scale >= 1, ">= 1")}
        for name, (ok, allowed) in checks.items():
            if not ok:
                raise ValueError(f"BendProtocol.{name} = {getattr(self, name)!r}: allowed {allowed}")


def _face_group(x, r_mean, xc, y_face, half_x=0.5e-3):
    return np.nonzero((np.abs(x[:, 0] - xc) < half_x) & (np.abs(x[:, 1] - y_face) < 2.0 * r_mean))[0]


def run_bend(sim, layout, protocol: BendProtocol | None = None, progress: bool = True, frame=None,
             checkpoint=None) -> dict:
    """Drive the bend test on ``sim`` (built from ``layout``); return the measured quantities.

    checkpoint: a :class:`dem.checkpoint.Checkpoint`: the run goes on from it if it holds this run's
    state, and saves to it every ``checkpoint.every_s`` of wall time."""
    p = protocol or BendProtocol()
    if sim.inertia_scale != p.inertia_scale:
        raise ValueError(f"run_bend: the simulation's inertia_scale {sim.inertia_scale!r} is not the protocol's "
                         f"{p.inertia_scale!r}; build it with make_simulation(..., inertia_scale=protocol.inertia_scale)")
    sim.alpha = float(p.local_damping)
    spec = layout.specimen
    pins = spec.pin_centres_mm()
    rp = spec.pin_radius_mm * MM
    k_load = sim.add_circle_wall("load", np.array(pins["load"]) * MM, rp)
    sim.add_circle_wall("support_left", np.array(pins["support_left"]) * MM, rp)
    sim.add_circle_wall("support_right", np.array(pins["support_right"]) * MM, rp)
    rm = sim.model.mean_radius
    g_mid = _face_group(sim.x0, rm, spec.midspan_x_mm * MM, 0.0)
    g_sup = np.concatenate([_face_group(sim.x0, rm, xs * MM, 0.0) for xs in spec.support_x_mm])
    y_pin0 = sim.wgeo[k_load, 1]
    min_broken = max(1, int(0.5 * spec.height_mm * MM / (2.0 * rm)))
    travel, force, gauge = [0.0], [0.0], [0.0]
    peak = 0.0
    failed = False
    t = 0.0
    max_travel = p.max_travel_mm * MM
    est_steps = int((max_travel / p.velocity_m_s + p.ramp_s) / sim.dt)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=round(p.max_travel_mm, 3), desc="dem bend", unit="mm", leave=False,
                   bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} mm [{elapsed}<{remaining}]{postfix}")
    frame_every = max(1, int(0.5 * est_steps / max(p.frames, 1)))
    next_frame = 0
    matrix_bonds = np.nonzero(sim.bfam == 0)[0]
    t_below = None           # time the force fell below drop_fraction x peak (None: it is above)
    t_slow = d_slow = None   # time and pin travel when the first matrix bond broke (start of the slow phase)
    saved = resume(checkpoint, sim, frame, ("travel", "force", "gauge", "peak", "t", "t_below", "t_slow", "d_slow",
                                            "next_frame"))
    if saved is not None:    # the walls, groups and y_pin0 above are the same on a restored run
        travel, force, gauge, peak, t, t_below, t_slow, d_slow, next_frame = saved
    while True:
        tm = t + 0.5 * p.record_every * sim.dt
        vel = p.velocity_m_s * min(1.0, tm / p.ramp_s)
        if t_slow is None and p.slow_factor < 1.0 and np.any(sim.brk_step[matrix_bonds] >= 0):
            t_slow, d_slow = t, travel[-1]
        if t_slow is not None:
            vel *= 1.0 - (1.0 - p.slow_factor) * min(1.0, (tm - t_slow) / p.slow_ramp_s)
        sim.set_wall_velocity(k_load, (0.0, -vel))
        sim.run_steps(p.record_every)
        t = sim.step * sim.dt
        d = y_pin0 - sim.wgeo[k_load, 1]
        fy = sim.wall_force(k_load)[1]        # reaction on the loading pin (N per m, chunk mean), > 0 up
        uy = sim.x[:, 1] - sim.x0[:, 1]
        gz = float(np.mean(uy[g_sup]) - np.mean(uy[g_mid])) if len(g_mid) and len(g_sup) else float("nan")
        travel.append(d)
        force.append(fy)
        gauge.append(gz)
        if frame is not None and sim.step >= next_frame:
            frame(sim, t)
            next_frame = sim.step + frame_every
        if bar is not None:
            bar.n = round(d / MM, 3)
            bar.set_postfix_str(f"F={fy * MM * spec.thickness_mm:.0f} N, broken={len(sim.broken())}")
            bar.refresh()
        if fy > peak:
            peak = fy
        if peak > 0 and fy < p.drop_fraction * peak and len(sim.broken()) >= min_broken:
            # a drop with (almost) no broken bond is a start-up oscillation or local damage at a
            # pin, not a failure: require broken bonds for a crack through half the height, and
            # the drop held for confirm_s (a ringing dip recovers within a period)
            if t_below is None:
                t_below = t
            if t - t_below >= p.confirm_s:
                failed = True
                break
        else:
            t_below = None
        if d >= max_travel:
            break
        tick(checkpoint, sim, frame, travel=travel, force=force, gauge=gauge, peak=peak, t=t, t_below=t_below,
             t_slow=t_slow, d_slow=d_slow, next_frame=next_frame)
    if bar is not None:
        bar.close()
    if frame is not None:
        frame(sim, t)
    travel = np.array(travel)
    force = np.array(force)
    gauge = np.array(gauge)
    f3d = force * MM * spec.thickness_mm          # N per m -> N per mm -> N on a bar of thickness_mm
    k_pin = initial_slope(travel / MM, f3d)
    k_gauge = initial_slope(gauge / MM, f3d)
    broken = broken_bond_table(sim)
    half = spec.span_mm / 2.0
    return {
        "deflection_mm": (travel / MM).tolist(),
        "force_n": f3d.tolist(),
        "midspan_gauge_mm": (gauge / MM).tolist(),
        "peak_force_n": float(f3d.max()),
        "peak_line_force_n_per_mm": float(force.max() * MM),
        "trs_mpa": float(spec.trs_from_line_force_mpa(force.max() * MM)) if failed else None,
        "failed": failed,
        "stiffness_n_per_mm": k_pin,
        "stiffness_midspan_gauge_n_per_mm": k_gauge,
        "e_app_pin_travel_gpa": apparent_modulus_gpa(k_pin, spec),
        "e_app_midspan_gauge_gpa": apparent_modulus_gpa(k_gauge, spec),
        "broken_bonds": broken,
        "crack_path_mm": crack_path_mm(broken, (spec.midspan_x_mm - half, spec.midspan_x_mm + half), 2 * rm / MM * 2),
        "debonded_grains": debonded_grains(sim),
        "protocol": p.__dict__.copy(),
        "slow_phase_from_mm": None if d_slow is None else float(d_slow / MM),
    }


def timoshenko_line_stiffness(e_pa: float, nu: float, span_m: float, h_m: float, kappa: float = 5.0 / 6.0) -> float:
    """Midspan stiffness of a simply supported beam under a central load, per unit thickness (N/m per m).

    1/k = L^3 / (48 E I) + L / (4 kappa G A), I = h^3 / 12, A = h, G = E / (2 (1 + nu))  (Timoshenko)."""
    g = e_pa / (2.0 * (1.0 + nu))
    return 1.0 / (span_m**3 / (48.0 * e_pa * h_m**3 / 12.0) + span_m / (4.0 * kappa * g * h_m))


def modulus_from_line_stiffness(k_line: float, nu: float, span_m: float, h_m: float, kappa: float = 5.0 / 6.0) -> float:
    """Inverse of :func:`timoshenko_line_stiffness` for E (Pa): E = k [L^3 / (4 h^3) + L (1 + nu) / (2 kappa h)]."""
    return k_line * (span_m**3 / (4.0 * h_m**3) + span_m * (1.0 + nu) / (2.0 * kappa * h_m))


def gauge_stiffness_elastic(rec, lo_mm: float = 0.25, hi_mm: float = 0.65) -> float:
    """Midspan-gauge stiffness (N/mm, 3D) of an elastic bend record, fitted past the start-up transient."""
    g = np.array(rec.extra["midspan_gauge_mm"])
    f = np.array(rec.force_n)
    sel = (g > lo_mm) & (g < hi_mm)
    return float(np.polyfit(g[sel], f[sel], 1)[0])


def apparent_modulus_gpa(k_n_per_mm, spec) -> float | None:
    """Apparent flexural modulus (GPa) of a three-point bend stiffness k (N/mm, bar ``spec.thickness_mm``
    wide): Euler-Bernoulli E = k L^3 / (48 I), I = b h^3 / 12, i.e. k L^3 / (4 b h^3) (fem.calibrate
    reads the lab's and its own E the same way)."""
    if k_n_per_mm is None:
        return None
    return float(k_n_per_mm * spec.span_mm**3 / (4.0 * spec.thickness_mm * spec.height_mm**3) / 1e3)


def pin_stiffness_elastic(rec, f_lo_n: float, f_hi_n: float) -> float:
    """Pin-travel stiffness (N/mm, 3D) of an elastic bend record: least-squares slope of force against
    loading-pin travel over the force band f_lo_n..f_hi_n (N), the band the record's 10-40 % of peak
    would cover at that peak."""
    d = np.array(rec.deflection_mm)
    f = np.array(rec.force_n)
    k = int(np.argmax(f))
    sel = np.nonzero((f[: k + 1] >= f_lo_n) & (f[: k + 1] <= f_hi_n))[0]
    if len(sel) < 3:
        raise RuntimeError(f"elastic bend: fewer than 3 records between {f_lo_n:.0f} and {f_hi_n:.0f} N "
                           f"(peak {f.max():.0f} N): run it further")
    return float(np.polyfit(d[sel], f[sel], 1)[0])
