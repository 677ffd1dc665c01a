"""dem.calibrate.calibrate_level's procedure on a synthetic model (no DEM runs): the fits find planted
parameters, and a target the model cannot reach is reported as missed, not hidden."""

import pytest

import dem.calibrate as C


class _Rec:
    def __init__(self, **kw):
        self.trs_mpa = self.ucs_mpa = self.e_gpa = self.nu = None
        self.peak_force_n, self.stiffness_n_per_mm, self.wall_s = 1.0, 1.0, 0.0
        self.debonded_grains = []
        self.extra = {"e_app_pin_travel_gpa": 13.8, "stiffness_midspan_gauge_n_per_mm": 1.0,
                      "e_app_midspan_gauge_gpa": 15.0, "n_broken_bonds": 1}
        self.__dict__.update(kw)


def _synthetic(monkeypatch, ratio_floor):
    """TRS = 4.5e-7 sigma min(1, r / 0.3) MPa; UCS = TRS x max(ratio_floor, 1 + 1.75 r); grit = 3e-7 sigma_b N."""
    def fake_run(layout, test, level_name, level, seed, progress, protocol=None):
        m = level["matrix"]
        r = m["pb_shear_pa"] / m["pb_tensile_pa"]
        trs = 4.5e-7 * m["pb_tensile_pa"] * min(1.0, r / 0.3)
        if test == "bend":
            return _Rec(trs_mpa=trs)
        return _Rec(ucs_mpa=trs * max(ratio_floor, 1.0 + 1.75 * r), e_gpa=30.0, nu=0.1)

    def fake_grit(case, level_name, level, seeds=None):
        return {"mean_n": 3e-7 * level["boundary"]["pb_tensile_pa"], "seed_means_n": []}

    monkeypatch.setattr(C, "_run", fake_run)
    monkeypatch.setattr(C, "grit_mean", fake_grit)
    monkeypatch.setattr(C, "_moduli_readings", lambda *a, **k: {
        "e_app_pin_travel_gpa": 13.8, "e_app_midspan_gauge_gpa": 15.0, "k_pin_n_per_mm": 1.0,
        "k_gauge_n_per_mm": 1.0})
    monkeypatch.setattr(C, "_add_compression", lambda reading, *a: reading.update(
        e_timoshenko_gauge_gpa=17.0, e_compression_elastic_gpa=29.0, nu_compression=0.1))
    monkeypatch.setattr(C, "calibrate_diamond", lambda *a, **k: {"result": {}})


def test_procedure_finds_trs_ucs_and_grit_where_the_model_can_reach_them(monkeypatch):
    _synthetic(monkeypatch, ratio_floor=1.0)
    level, hist = C.calibrate_level("coarse", log=lambda *a: None, fit_ucs=True)
    res = hist["result"]
    assert res["trs_mpa"] == pytest.approx(C.TARGETS["trs_mpa"], rel=0.02)
    assert res["ucs_mpa"] == pytest.approx(C.TARGETS["ucs_mpa"], rel=0.05)
    # the planted ratio: UCS / TRS = 1 + 1.75 r = 1.501 at r = 0.286
    assert res["matrix_pb_shear_over_tensile"] == pytest.approx(0.286, rel=0.05)
    assert res["grit_h230_n"] == pytest.approx(C.TARGETS["grit_h230_n"], rel=0.02)
    # the boundary keeps its own shear / tensile ratio (Table 4's 1), not the matrix's
    assert level["boundary"]["pb_shear_pa"] == pytest.approx(level["boundary"]["pb_tensile_pa"])


def test_an_unreachable_ucs_is_reported_missed_with_trs_still_on_target(monkeypatch):
    _synthetic(monkeypatch, ratio_floor=1.7)          # the model cannot go below UCS / TRS = 1.7
    level, hist = C.calibrate_level("coarse", log=lambda *a: None, fit_ucs=True)
    res = hist["result"]
    assert res["trs_mpa"] == pytest.approx(C.TARGETS["trs_mpa"], rel=0.02)
    assert res["ucs_mpa"] / res["trs_mpa"] == pytest.approx(1.7, rel=0.01)
    assert res["ucs_mpa"] > 1.1 * C.TARGETS["ucs_mpa"]                 # missed, and the file says so


def test_without_fit_ucs_the_ratio_stays_and_ucs_is_reported(monkeypatch):
    _synthetic(monkeypatch, ratio_floor=1.0)
    level, hist = C.calibrate_level("coarse", log=lambda *a: None)
    res = hist["result"]
    assert res["matrix_pb_shear_over_tensile"] == 1.0            # Table 4's ratio, untouched
    assert res["trs_mpa"] == pytest.approx(C.TARGETS["trs_mpa"], rel=0.02)
    assert res["ucs_mpa"] == pytest.approx(2.75 * res["trs_mpa"])  # the planted UCS / TRS at r = 1


def test_packings_fit_the_mean_over_packings_not_one_packing(monkeypatch):
    """A planted packing effect: bending E and TRS of seed k scaled by g_k = 0.86 / 1.00 / 1.14 (mean 1),
    the kind of draw measured at coarse (docs/validation.md, Packing statistics). Fitted on seed 0 alone the moduli and
    strength come out 1 / 0.86 too high; fitted on the mean of three packings they do not."""
    _synthetic(monkeypatch, ratio_floor=1.0)
    g = {0: 0.86, 1: 1.0, 2: 1.14}
    e0 = C.start_level("pb_only")["matrix"]["contact_modulus_pa"]

    def fake_moduli(level_name, level, seed, progress, compression=True):
        e = 10.0 * level["matrix"]["contact_modulus_pa"] / e0 * g[seed]
        return {"e_app_pin_travel_gpa": e, "e_app_midspan_gauge_gpa": 1.07 * e, "k_pin_n_per_mm": 1.0,
                "k_gauge_n_per_mm": 1.0}

    def fake_run(layout, test, level_name, level, seed, progress, protocol=None):
        trs = 4.5e-7 * level["matrix"]["pb_tensile_pa"] * g[seed]
        return _Rec(trs_mpa=trs) if test == "bend" else _Rec(ucs_mpa=1.5 * trs, e_gpa=30.0, nu=0.1)

    monkeypatch.setattr(C, "_moduli_readings", fake_moduli)
    monkeypatch.setattr(C, "_run", fake_run)
    one, h1 = C.calibrate_level("coarse", log=lambda *a: None, packings=1)
    three, h3 = C.calibrate_level("coarse", log=lambda *a: None, packings=3)
    assert h1["matrix_seeds"] == [0] and h3["matrix_seeds"] == [0, 1, 2]
    ratio_e = three["matrix"]["contact_modulus_pa"] / one["matrix"]["contact_modulus_pa"]
    ratio_s = three["matrix"]["pb_tensile_pa"] / one["matrix"]["pb_tensile_pa"]
    assert ratio_e == pytest.approx(0.86, rel=0.03)
    assert ratio_s == pytest.approx(0.86, rel=0.03)
    readings = h3["steps"][0]["readings"]
    assert set(readings[-1]["per_seed"]) == {"0", "1", "2"}
    assert h3["result"]["trs_mpa"] == pytest.approx(C.TARGETS["trs_mpa"], rel=0.02)
    with pytest.raises(ValueError, match="packings = 0"):
        C.calibrate_level("coarse", log=lambda *a: None, packings=0)


def test_calibrate_uses_each_levels_default_packings(monkeypatch, tmp_path):
    """Without --packings each level takes DEFAULT_PACKINGS: eight at coarse (a mean to 2 % at a CV of 5.7 %)."""
    seen = {}

    def fake_level(lvl, **kw):
        seen[lvl] = kw["packings"]
        return C.start_level("pb_only"), {"matrix_seeds": list(range(kw["packings"]))}

    monkeypatch.setattr(C, "calibrate_level", fake_level)
    doc = C.calibrate(tmp_path / "p.json", resolutions=("coarse", "default"), log=lambda *a: None, cache_dir=None)
    assert seen == {"coarse": C.DEFAULT_PACKINGS["coarse"], "default": C.DEFAULT_PACKINGS["default"]}
    assert C.DEFAULT_PACKINGS["coarse"] == 8
    assert doc["provenance"]["matrix_packings"] == seen
    C.calibrate(tmp_path / "q.json", resolutions=("coarse",), log=lambda *a: None, cache_dir=None, packings=2)
    assert seen["coarse"] == 2
    # a level calibrated into a file that has another keeps the other's packings and grit seeds
    doc = C.calibrate(tmp_path / "q.json", resolutions=("default",), log=lambda *a: None, cache_dir=None)
    assert doc["provenance"]["matrix_packings"] == {"coarse": 2, "default": C.DEFAULT_PACKINGS["default"]}
    assert doc["provenance"]["grit_seeds"] == {lvl: list(C.grit_seeds(lvl)) for lvl in ("coarse", "default")}


def test_grit_mean_runs_the_levels_packings_and_reports_their_standard_error(monkeypatch):
    """At coarse the grit mean runs GRIT_PACKINGS["coarse"] packings (twelve); planted packing means
    40 + 5 k N give the standard error std / sqrt(n) over packings, not over runs."""
    import numpy as np

    seen = []

    def fake_orientation_mean(case, params=None, resolution="coarse", seed=0, cache_dir=None, **kw):
        seen.append(seed)
        f = 40.0 + 5.0 * seed
        return {"mean_n": f, "per_angle": [{"critical_force_n": f + d} for d in (-1.0, 0.0, 1.0)]}

    monkeypatch.setattr(C, "orientation_mean", fake_orientation_mean)
    m = C.grit_mean("grit-h230", "coarse", C.start_level("pb_only"))
    assert seen == list(range(C.GRIT_PACKINGS["coarse"])) and len(seen) == 12
    means = 40.0 + 5.0 * np.arange(12)
    assert m["mean_n"] == pytest.approx(means.mean())
    assert m["standard_error_over_packings_n"] == pytest.approx(means.std(ddof=1) / np.sqrt(12))
    seen.clear()
    C.grit_mean("grit-h230", "fine", C.start_level("pb_only"))
    assert seen == list(range(C.GRIT_PACKINGS["fine"])) == [0, 1, 2]


def test_matrix_fracture_energy_is_the_lab_bars_energy_at_its_peak_per_section():
    """G_f = TRS^2 S / (18 E): the elastic energy F^2 / (2 k) of the lab's bar at its peak over b h."""
    from cases import get_layout
    spec = get_layout("matrix").specimen
    b, h, s = spec.thickness_mm * 1e-3, spec.height_mm * 1e-3, spec.span_mm * 1e-3
    trs, e = C.TARGETS["trs_mpa"] * 1e6, C.TARGETS["e_gpa"] * 1e9
    f = 2.0 * trs * b * h**2 / (3.0 * s)
    k = 48.0 * e * (b * h**3 / 12.0) / s**3
    assert C.matrix_fracture_energy_j_m2() == pytest.approx(f * f / (2.0 * k) / (b * h), rel=1e-12)
    assert s == pytest.approx(0.025)                       # the paper's span (Chen et al. 2018, Sec. 2)


def test_calibrate_level_softens_the_matrix_only(monkeypatch):
    _synthetic(monkeypatch, ratio_floor=0.0)
    level, hist = C.calibrate_level("coarse", log=lambda *a: None)
    assert level["matrix"]["pb_fracture_energy_j_m2"] == C.matrix_fracture_energy_j_m2()
    assert level["boundary"]["pb_fracture_energy_j_m2"] == 0.0 and level["diamond"]["pb_fracture_energy_j_m2"] == 0.0
    assert hist["matrix_fracture_energy_j_m2"] == C.matrix_fracture_energy_j_m2()
    brittle, _ = C.calibrate_level("coarse", log=lambda *a: None, softening=False)
    assert brittle["matrix"]["pb_fracture_energy_j_m2"] == 0.0


def test_series_boundary_is_set_before_the_first_run_and_recorded(monkeypatch):
    seen = []
    _synthetic(monkeypatch, ratio_floor=0.0)
    inner = C._mean_readings

    def spy(level_name, level, seeds, progress):
        seen.append(level["boundary"].get("series_stiffness"))
        return inner(level_name, level, seeds, progress)
    monkeypatch.setattr(C, "_mean_readings", spy)
    level, hist = C.calibrate_level("coarse", log=lambda *a: None, series_boundary=True)
    assert seen and set(seen) == {1.0}
    assert level["boundary"]["series_stiffness"] == 1.0 and hist["series_boundary"] is True
    plain, hist0 = C.calibrate_level("coarse", log=lambda *a: None)
    assert plain["boundary"]["series_stiffness"] == 0.0 and hist0["series_boundary"] is False
