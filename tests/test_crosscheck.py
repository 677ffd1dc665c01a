"""The cross-check report: D_TRS against each solver's own matrix, the paper beside it."""

import json

import pytest

from cases import ResultRecord, get_layout
from compare.crosscheck import crosscheck, format_crosscheck


def fake_run(case, solver, test, resolution, seed, params, out_dir, force, progress):
    """A pretend solver whose TRS falls 1 MPa per mm of contact length from its own sigma0."""
    layout = get_layout(case)
    sigma0 = {"dem": 1000.0, "fem": 1100.0}[solver]
    trs = sigma0 - layout.l_total_mm
    force = layout.specimen.force_from_trs_n(trs)
    shift = {"dem": 0.0, "fem": 0.3}[solver]
    rec = ResultRecord(test=test, solver=solver, case=layout.label, resolution=resolution,
                       layout_hash=layout.content_hash(), thickness_mm=12.0, deflection_mm=[0.0, 0.1, 0.2],
                       force_n=[0.0, force / 2, force], peak_force_n=force, trs_mpa=trs,
                       stiffness_n_per_mm={"dem": 5500.0, "fem": 5000.0}[solver],
                       stiffness_definition="load_pin_travel",
                       crack_path_mm=[[15.0 + shift, 0.0], [15.0 + shift, 6.0]],
                       debonded_grains=[1, 2] if solver == "dem" else [2, 3], wall_s=0.1, seed=seed)
    rec.save(out_dir / "result.json")
    return rec, False


def test_crosscheck_report(tmp_path):
    c = crosscheck("dist-D1", out_root=tmp_path, workers=2, processes=False, run=fake_run, progress=False)
    l_total = get_layout("dist-D1").l_total_mm
    assert c.solvers["dem"].d_trs_pct == pytest.approx(l_total / 1000.0 * 100)
    assert c.solvers["fem"].d_trs_pct == pytest.approx(l_total / 1100.0 * 100)
    assert c.stiffness_dem_vs_fem == pytest.approx(0.1)
    assert c.crack_path_mean_mm == pytest.approx(0.3) and c.debond_jaccard == pytest.approx(1 / 3)
    # the paper's Table 7 D1: PFC2D 788 MPa, 24.7 %
    assert c.paper["pfc2d_trs_mpa"] == 788 and c.paper["pfc2d_d_trs_pct"] == 24.7
    # apparent modulus E = k L^3 / (4 b h^3): 5500 N/mm on the 25 mm span of a 12 x 6 mm bar
    assert c.solvers["dem"].e_app_gpa == pytest.approx(5500 * 25**3 / (4 * 12 * 6**3) / 1e3)
    assert c.solvers["fem"].matrix_e_app_gpa == pytest.approx(5000 * 25**3 / (4 * 12 * 6**3) / 1e3)
    assert c.paper["lab_matrix_e_gpa"] == 13.8  # Table 1
    saved = json.loads((tmp_path / "dist-D1" / "crosscheck.json").read_text())
    assert saved["solvers"]["dem"]["trs_mpa"] == pytest.approx(1000.0 - l_total)
    assert (tmp_path / "dist-D1" / "crosscheck.png").stat().st_size > 10_000
    text = format_crosscheck(c)
    assert "D_TRS" in text and "+10.0 %" in text and "788" in text and "apparent E" in text and "8.3" in text


def test_crosscheck_keeps_failures(tmp_path):
    def failing(case, solver, **kw):
        if solver == "fem" and case != "matrix":
            raise RuntimeError("did not converge")
        return fake_run(case, solver, **kw)

    c = crosscheck("conc-25", out_root=tmp_path, workers=1, processes=False, run=failing, progress=False)
    assert "fem/conc-25" in c.failures and "did not converge" in c.failures["fem/conc-25"]
    assert c.solvers["fem"].trs_mpa is None and c.solvers["dem"].trs_mpa is not None
    assert c.stiffness_dem_vs_fem is None


def test_crosscheck_over_packings_means_the_dem_and_runs_the_fem_once(tmp_path):
    """The DEM on three packings whose matrix strength differs by seed (900 / 1000 / 1100 MPa, planted):
    the summary holds their means, each seed's values and the spread; the FEM (deterministic) runs once."""
    def seeded(case, solver, **kw):
        rec, reused = fake_run(case, solver, **kw)
        if solver == "dem":
            rec.trs_mpa += 100.0 * (kw["seed"] - 1)
            rec.stiffness_n_per_mm += 100.0 * kw["seed"]
            rec.save(kw["out_dir"] / "result.json")
        return rec, reused

    c = crosscheck("dist-D1", out_root=tmp_path, workers=2, processes=False, run=seeded, progress=False,
                   seeds=(0, 1, 2))
    l_total = get_layout("dist-D1").l_total_mm
    fem_runs = sorted(p.relative_to(tmp_path / "fem").as_posix() for p in (tmp_path / "fem").rglob("result.json"))
    assert fem_runs == ["dist-D1/result.json", "matrix/result.json"]
    assert len(list((tmp_path / "dem").rglob("result.json"))) == 6
    dem = c.solvers["dem"]
    assert dem.seeds == [0, 1, 2] and c.solvers["fem"].seeds == [0]
    assert dem.sigma0_per_seed == pytest.approx([900.0, 1000.0, 1100.0])
    assert dem.trs_per_seed == pytest.approx([900.0 - l_total, 1000.0 - l_total, 1100.0 - l_total])
    assert dem.trs_mpa == pytest.approx(1000.0 - l_total) and dem.sigma0_mpa == pytest.approx(1000.0)
    assert dem.trs_std_mpa == pytest.approx(100.0) and dem.sigma0_std_mpa == pytest.approx(100.0)
    assert dem.d_trs_pct == pytest.approx(l_total / 1000.0 * 100)          # of the means
    assert dem.d_trs_per_seed == pytest.approx([l_total / z * 100 for z in (900.0, 1000.0, 1100.0)])
    assert dem.stiffness_n_per_mm == pytest.approx(5600.0)
    assert c.stiffness_dem_vs_fem == pytest.approx(0.12)
    assert c.solvers["fem"].trs_std_mpa is None
    assert (tmp_path / "dem" / "dist-D1" / "seed-2" / "result.json").is_file()
    assert (tmp_path / "fem" / "dist-D1" / "result.json").is_file()
    text = format_crosscheck(c)
    assert "std over packings" in text and "3 packings" in text and "100.0" in text


def test_crosscheck_rejects_bad_seeds(tmp_path):
    with pytest.raises(ValueError, match="seeds"):
        crosscheck("dist-D1", out_root=tmp_path, run=fake_run, progress=False, seeds=())
    with pytest.raises(ValueError, match="seeds"):
        crosscheck("dist-D1", out_root=tmp_path, run=fake_run, progress=False, seeds=(1, 1))
