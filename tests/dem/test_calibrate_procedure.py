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

    def fake_grit(case, level_name, level, seeds=C.GRIT_SEEDS):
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
