"""The series' agreement and verdict rules on constructed data with known answers (no solver runs).

Each rule gets a planted effect it must find, a planted null it must not call, and a spread that makes it
undecided. D_TRS values are made up here; the paper's numbers come from cases/data/paper_pfc2d.csv.
"""

import numpy as np
import pytest
from scipy import stats

from cases.measured import lookup, paper_pfc2d
from compare.agreement import dtrs_slope_per_mm, kendall_tau
from compare.series import expand, interval, jobs_of
from compare.verdicts import (EFFECT_MARGIN_PCT, CaseData, difference, null_verdict, paper_inconsistencies,
                              reading_of, scatter_verdict, strong_effect_verdict, trend_verdict, verdicts)


def case(name, groups, l_total=100.0, conc=50.0, size=550.0, n_rows=None, series=()):
    return CaseData(name, list(series), l_total, conc, size, n_rows, groups)


def ensemble(mean, spread, n=3, solver="fem"):
    """n layouts of one deterministic run each, at mean + spread * (-1, 0, +1, ...)."""
    offs = np.linspace(-1.0, 1.0, n)
    return {solver: [[mean + spread * o] for o in offs]}


def test_interval_is_the_student_t_interval_of_the_mean():
    iv = interval([1.0, 2.0, 3.0], "layouts")
    assert iv.mean == 2.0 and iv.std == pytest.approx(1.0)
    assert iv.half == pytest.approx(stats.t.ppf(0.975, 2) / np.sqrt(3))   # 2.484
    assert interval([5.0], "packings", deterministic=True).half == 0.0     # one deterministic run: a point
    assert interval([5.0], "packings").lo is None                          # one stochastic run: no spread known


def test_planted_slope_is_supported_its_reverse_contradicted_and_a_wide_spread_undecided():
    concs = (25.0, 50.0, 75.0, 100.0)
    rising = [case(f"c{c:g}", ensemble(0.2 * c, 0.5), conc=c) for c in concs]
    v = trend_verdict(1, rising, "fem", "concentration_pct", +1, "conc_pct")
    assert v.verdict == "supported"
    assert v.numbers["slope_pct_per_conc_pct"] == pytest.approx(0.2, rel=1e-9)
    falling = [case(f"c{c:g}", ensemble(30 - 0.2 * c, 0.5), conc=c) for c in concs]
    assert trend_verdict(1, falling, "fem", "concentration_pct", +1, "conc_pct").verdict == "contradicted"
    # the single-layout FEM reading 24.2 / 13.0 / 21.6 / 15.1 % with a +-6 % layout spread: undecided
    noisy = [case(f"c{c:g}", ensemble(m, 6.0), conc=c) for c, m in zip(concs, (24.2, 13.0, 21.6, 15.1))]
    assert trend_verdict(1, noisy, "fem", "concentration_pct", +1, "conc_pct").verdict == "undecided"
    # claim 2's sign: the paper says D_TRS falls as grains get larger
    sizes = [case(f"s{s:g}", ensemble(30 - 0.03 * s, 0.3), size=s) for s in (550.0, 380.0, 270.0)]
    assert trend_verdict(2, sizes, "fem", "mean_size_um", -1, "um").verdict == "supported"
    assert trend_verdict(1, rising[:1], "fem", "concentration_pct", +1, "conc_pct").verdict == "undecided"


def test_dtrs_slope_per_mm_and_kendall_tau():
    rng = np.random.default_rng(3)
    x = np.repeat([77.0, 154.0, 231.0, 308.0], 3)
    y = 0.08 * x + 2.0 + rng.normal(0.0, 0.5, len(x))
    sl = dtrs_slope_per_mm(x, y)
    ref = stats.linregress(x, y)
    assert sl.slope_per_mm == pytest.approx(ref.slope) and sl.stderr == pytest.approx(ref.stderr) and sl.n == 12
    assert abs(sl.slope_per_mm - 0.08) < 3 * sl.stderr                    # the planted slope, within its error
    assert dtrs_slope_per_mm([171.5] * 4, [10, 20, 15, 30]) is None         # L_total held fixed (rows, mix)
    assert kendall_tau([1, 2, 3, 4], [10, 20, 30, 40]).tau == pytest.approx(1.0)
    assert kendall_tau([1, 2, 3, 4], [40, 30, 20, 10]).tau == pytest.approx(-1.0)
    assert kendall_tau([1, 2, 3], [5, 5, 5]) is None


def test_no_effect_claim_is_an_equivalence_within_the_margin():
    names = ("S1", "S2", "S3", "S4")
    null = [case(n, ensemble(22.0 + 0.2 * k, 0.3)) for k, n in enumerate(names)]
    v = null_verdict(4, null, "fem")
    assert v.verdict == "supported" and v.numbers["largest_diff_plus_spread_pct"] < EFFECT_MARGIN_PCT
    planted = null[:3] + [case("S4", ensemble(32.0, 0.3))]
    v = null_verdict(4, planted, "fem")
    assert v.verdict == "contradicted" and "S4" in v.reason
    wide = [case(n, ensemble(22.0 + 0.2 * k, 8.0)) for k, n in enumerate(names)]
    assert null_verdict(4, wide, "fem").verdict == "undecided"


def test_difference_is_called_only_beyond_the_combined_spread():
    a, b = case("a", ensemble(20.0, 1.0)), case("b", ensemble(22.0, 1.0))
    d = difference(a, b, "fem")
    h = stats.t.ppf(0.975, 2) * 1.0 / np.sqrt(3)   # each: s = 1 over three layouts
    assert d["diff"] == pytest.approx(-2.0) and d["half"] == pytest.approx(np.hypot(h, h))
    assert d["called"] is False                    # 2.0 < 3.51
    one_dem_run = case("c", {"dem": [[30.0]]})
    assert difference(one_dem_run, a, "dem")["called"] is None


def test_strong_effect_and_the_d3_d4_reading():
    inc = {i["id"]: i for i in paper_inconsistencies()}["d3-d4-rows"]
    # points (the FEM on fixed layouts): D4 far below D3 as Table 7 prints it
    table = {"dist-D1": 24.7, "dist-D2": 29.8, "dist-D3": 30.3, "dist-D4": 12.3}
    cases = {n: case(n, {"fem": [[v]]}) for n, v in table.items()}
    v = strong_effect_verdict(5, list(cases.values()), "fem")
    assert v.verdict == "supported"
    assert reading_of(inc, cases, "fem")[0] == "three_rows_lose_more"
    # the FEM reading: three rows 9.6 %, six rows 28.7 %: the text's reading
    flipped = {**cases, "dist-D3": case("dist-D3", {"fem": [[9.6]]}), "dist-D4": case("dist-D4", {"fem": [[28.7]]})}
    assert reading_of(inc, flipped, "fem")[0] == "six_rows_lose_more"
    # within their spread: neither reading
    close = {"dist-D3": case("dist-D3", ensemble(20.0, 3.0)), "dist-D4": case("dist-D4", ensemble(21.0, 3.0))}
    assert reading_of(inc, close, "fem")[0] == "neither (within the spread)"
    flat = [case(n, {"fem": [[20.0 + 0.5 * k]]}) for k, n in enumerate(table)]
    assert strong_effect_verdict(5, flat, "fem").verdict == "contradicted"
    wide = [case(n, ensemble(20.0 + 3 * k, 10.0)) for k, n in enumerate(table)]
    assert strong_effect_verdict(5, wide, "fem").verdict == "undecided"


def test_scatter_between_layouts_against_the_packings():
    rng = np.random.default_rng(7)
    layout_effect = [[m + e for e in rng.normal(0, 0.5, 3)] for m in (15.0, 20.0, 25.0, 18.0)]
    assert scatter_verdict(6, case("r", {"dem": layout_effect}), "dem").verdict == "supported"
    no_effect = [list(rng.normal(20.0, 3.0, 3)) for _ in range(4)]
    v = scatter_verdict(6, case("r", {"dem": no_effect}), "dem")
    assert v.verdict == "undecided" and v.numbers["anova_p"] >= 0.05
    fem = scatter_verdict(6, case("r", ensemble(22.4, 3.3, n=6)), "fem")
    assert fem.verdict == "supported" and fem.numbers["std_over_layouts"] > 0
    assert scatter_verdict(6, case("r", {"fem": [[20.0]] * 3}), "fem").verdict == "contradicted"


def test_the_papers_own_printed_numbers():
    """Tables 6 and 7 as shipped: one PFC2D run per case, no spread printed, so on intervals the paper's own
    numbers decide neither claim; its Table 7 reads three rows losing 18 points more than six."""
    rows = paper_pfc2d()
    cases = {}
    for n in ("mix-S1", "mix-S2", "mix-S3", "mix-S4"):
        cases[n] = case(n, {"paper": [[lookup(rows, n, "d_trs_pct").value]]}, series=("mix",))
    for n in ("dist-D1", "dist-D2", "dist-D3", "dist-D4"):
        cases[n] = case(n, {"paper": [[lookup(rows, n, "d_trs_pct").value]]}, series=("distribution",))
    series = {"mix": [f"mix-S{k}" for k in range(1, 5)], "distribution": [f"dist-D{k}" for k in range(1, 5)]}
    out = {(v.claim, v.solver): v for v in verdicts(cases, series, ())}
    assert out[(4, "paper")].verdict == "undecided" and "not measured" in out[(4, "paper")].reason
    assert out[(5, "paper")].verdict == "undecided"
    assert out[(5, "paper")].reading == "three_rows_lose_more (as printed, no spread)"
    assert out[(5, "paper")].numbers["d3_minus_d4"]["diff"] == pytest.approx(18.0)


def test_expand_the_paper():
    plan = expand(["paper"], layout_seeds=3, packings=2)
    assert list(plan.series) == ["concentration", "size", "mix", "distribution", "rows", "random"]
    conc = plan.cases["conc-25"]
    assert conc.members == ["conc-25", "random:count=43,size_um=550,seed=26", "random:count=43,size_um=550,seed=27"]
    assert plan.cases["dist-D3"].members == ["dist-D3"] and not plan.cases["dist-D3"].random
    rnd = plan.cases[plan.series["random"][0]]
    assert rnd.members == [f"random-{c}" for c in "abcdef"] and rnd.random
    assert "verify-30-40-c50" in plan.cases
    jobs = jobs_of(plan, ("dem", "fem"))
    # D2's ensemble (seeds 1, 2, 3) is random-a, -b, -c; rows-3 / rows-6 are D3 / D4: each layout runs once
    fem = [m for s, m, _ in jobs if s == "fem"]
    assert len(fem) == 48 and fem[0] == "matrix"
    assert len([j for j in jobs if j[0] == "dem"]) == 2 * 48
    spec = expand(["random:conc_pct=25,size_um=550"], layout_seeds=4)
    (only,) = spec.cases.values()
    assert only.layout_seeds == [0, 1, 2, 3] and only.random
    with pytest.raises(ValueError, match="layout-seeds"):
        expand(["rows"], layout_seeds=0)
    with pytest.raises(ValueError, match="grit"):
        expand(["grit-h230"])


def test_store_location_keys_and_gc(tmp_path, monkeypatch):
    import json
    from dataclasses import asdict

    from cases import ResultRecord, get_layout
    from compare.store import KEY_FILE, Store, StoreError, run_key, store_root

    monkeypatch.delenv("DTRS_STORE", raising=False)
    assert store_root(tmp_path / "out") == tmp_path / "out" / "store"
    with pytest.raises(StoreError, match="DTRS_STORE"):
        store_root(None)
    monkeypatch.setenv("DTRS_STORE", str(tmp_path / "shared"))
    assert store_root(tmp_path / "out") == tmp_path / "shared"
    store = Store.at(None)
    lay = get_layout("matrix")
    key = run_key(lay, "fem", "bend", "coarse", 0)
    # the key follows every input: seed, resolution, solver, layout
    assert len({key.digest, run_key(lay, "fem", "bend", "coarse", 1).digest,
                run_key(lay, "fem", "bend", "default", 0).digest, run_key(lay, "dem", "bend", "coarse", 0).digest,
                run_key(get_layout("dist-D1"), "fem", "bend", "coarse", 0).digest}) == 5
    from dem.api import run_key as dem_key
    assert run_key(lay, "dem", "bend", "coarse", 2).digest == dem_key(lay, "bend", "coarse", 2)  # one rule

    def put(k, code=None):
        d = store.entry_dir(k)
        d.mkdir(parents=True)
        fields = asdict(k) if code is None else {**asdict(k), "code_hash": code}
        (d / KEY_FILE).write_text(json.dumps(fields))
        ResultRecord(test="bend", solver=k.solver, case=k.case, resolution=k.resolution, layout_hash=k.layout_hash,
                     thickness_mm=12.0, trs_mpa=1000.0, seed=k.seed).save(d / "result.json")

    put(key)
    stale = run_key(lay, "fem", "bend", "coarse", 5)
    put(stale, code="0" * 16)
    unfinished = store.entry_dir(run_key(lay, "fem", "bend", "coarse", 6))
    unfinished.mkdir(parents=True)
    assert store.get(key).trs_mpa == 1000.0
    rows = {e.seed: e for e in store.entries()}
    assert rows[0].current and rows[5].current is False
    assert not rows[None].finished and rows[None].current is None   # no key file, no record
    assert [e.seed for e in store.gc(dry_run=True)] == [5]
    store.gc()
    assert store.get(key) is not None and not store.entry_dir(stale).exists() and unfinished.exists()
    store.gc(unfinished=True)
    assert not unfinished.exists() and store.get(key) is not None


def _fake_store_run(store, plan, solvers, packings):
    """Records of a pretend pair of solvers in the store: TRS = sigma0 - L_total / 2 - 40 n_rows (MPa),
    sigma0 1000 (DEM, +-10 by packing) and 1100 (FEM); DEM 10 % stiffer, its crack 0.3 mm to the right."""
    import json
    from dataclasses import asdict

    from cases import ResultRecord, get_layout
    from compare.series import RunItem, jobs_of
    from compare.store import KEY_FILE, run_key

    items = []
    for solver, member, seed in jobs_of(plan, solvers):
        lay = get_layout(member)
        key = run_key(lay, solver, "bend", "coarse", seed)
        d = store.entry_dir(key)
        d.mkdir(parents=True, exist_ok=True)
        (d / KEY_FILE).write_text(json.dumps(asdict(key)))
        sigma0 = {"dem": 1000.0 + 10.0 * (seed - 1), "fem": 1100.0}[solver]
        spec = member if ":" in member else __import__("cases").CASES.get(member).spec
        rows = int(spec.split("n_rows=")[1].split(",")[0]) if "n_rows=" in spec else 0
        trs = sigma0 - (lay.l_total_mm / 2 + 40.0 * rows if lay.count else 0.0)
        f = lay.specimen.force_from_trs_n(trs)
        x = 15.0 + (0.3 if solver == "dem" else 0.0)
        ResultRecord(test="bend", solver=solver, case=lay.label, resolution="coarse", layout_hash=lay.content_hash(),
                     thickness_mm=12.0, deflection_mm=[0.0, 0.05, 0.1], force_n=[0.0, f / 2, f], peak_force_n=f,
                     trs_mpa=trs, stiffness_n_per_mm={"dem": 5500.0, "fem": 5000.0}[solver],
                     stiffness_definition="load_pin_travel", crack_path_mm=[[x, 0.0], [x, 6.0]],
                     debonded_grains=[1, 2] if solver == "dem" else [2, 3], wall_s=1.0, seed=seed
                     ).save(d / "result.json")
        items.append(RunItem(solver, member, seed, "done", str(d), 1.0))
    return items


def test_report_of_constructed_records(tmp_path):
    import json

    from cases import get_layout
    from compare.report import summary_table, write_report
    from compare.series import aggregate
    from compare.store import Store

    plan = expand(["rows"], layout_seeds=3, packings=3)
    store = Store(tmp_path / "store")
    items = _fake_store_run(store, plan, ("dem", "fem"), 3)
    res = aggregate(plan, ("dem", "fem"), items, "coarse")
    paths = write_report(res, tmp_path)
    agr = json.loads(paths["agreement"].read_text())
    l_total = get_layout("rows-3").l_total_mm
    r3 = agr["cases"]["rows-3"]
    # FEM: one deterministic run: a point; D_TRS against its own 1100 MPa matrix
    assert r3["solvers"]["fem"]["dtrs_pct"]["basis"] == "point"
    assert r3["solvers"]["fem"]["dtrs_pct"]["mean"] == pytest.approx((l_total / 2 + 120.0) / 1100.0 * 100)
    # DEM: three packings of sigma0 990 / 1000 / 1010 and the same offsets: D_TRS against the mean 1000 MPa
    dem = r3["solvers"]["dem"]["dtrs_pct"]
    assert dem["basis"] == "packings" and dem["n"] == 3
    assert dem["mean"] == pytest.approx((l_total / 2 + 120.0) / 1000.0 * 100)
    assert dem["std"] == pytest.approx(1.0)    # 10 MPa over 1000 MPa
    assert r3["stiffness_ratio"] == pytest.approx(1.1) and r3["crack_path_mean_mm"] == pytest.approx(0.3)
    assert r3["crack_path_hausdorff_mm"] == pytest.approx(0.3) and r3["debonded_jaccard"] == pytest.approx(1 / 3)
    ser = agr["series"]["rows"]
    assert ser["dtrs_slope_per_mm"]["fem"] is None              # L_total is the same for every row count
    assert ser["kendall_tau"]["dem_vs_fem"]["tau"] == pytest.approx(1.0)
    v5 = {v["solver"]: v for v in agr["verdicts"] if v["claim"] == 5}
    assert v5["fem"]["verdict"] == "supported"                 # 40 MPa a row on 1100 MPa: 3.6 % a row, points
    assert v5["fem"]["numbers"]["rows_slope_pct_per_row"]["slope"] == pytest.approx(40.0 / 1100 * 100)
    page = paths["html"].read_text()
    assert page.count("data:image/png;base64,") == 3             # D_TRS vs L_total, forces, cracks (no VTK here)
    assert "rows-3" in summary_table(agr)


@pytest.mark.parametrize("argv, fragment", [
    (["compare", "paper", "--layout-seeds", "0"], "--layout-seeds = 0: allowed an integer >= 1"),
    (["compare", "rows", "conc-33"], "case 'conc-33': not in the catalogue"),
    (["compare", "rows", "--packings", "0"], "--packings = 0"),
    (["compare", "dist-D1", "--results-md", "x.md"], "series options"),
    (["compare", "rows", "grit-h230"], "grit-shear case"),
    (["compare", "size", "--solver", "fem", "--params", "fem=/no/such.json"], "no such file"),
    (["compare", "size", "--solver", "fem", "--params", "dem=x.json"], "allowed SOLVER=FILE"),
])
def test_series_compare_refuses_bad_input_before_any_run(capsys, tmp_path, argv, fragment):
    from compare.cli import main

    code = main(argv + ["--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and err.startswith("dtrs: error:")
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize("argv", [["compare", "--help"], ["store", "--help"], ["store", "ls", "--help"],
                                  ["store", "gc", "--help"]])
def test_help_of_the_series_commands(capsys, argv):
    from compare.cli import main

    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0 and "usage: dtrs" in capsys.readouterr().out


def test_store_run_commits_one_set_and_reuses_it(tmp_path, monkeypatch):
    """Store.run through a pretend solver: the run writes into the entry's staging folder, the entry gets
    result.json on commit, and the second call reuses it without running."""
    import types

    import compare.store as st
    from cases import ResultRecord

    calls = []

    def run(layout, test, resolution, seed, params, out_dir, progress, vtk):
        calls.append(out_dir)
        assert out_dir.name == ".dtrs-staging"
        rec = ResultRecord(test=test, solver="fem", case=layout.label, resolution=resolution,
                           layout_hash=layout.content_hash(), thickness_mm=12.0, trs_mpa=990.0, seed=seed)
        rec.save(out_dir / "result.json")
        return rec

    fake = types.SimpleNamespace(run=run, params_hash=lambda p, r: "p", code_hash=lambda t: "c" * 16, SEEDED=False)
    monkeypatch.setattr(st, "_solver_api", lambda s: fake)
    store = st.Store(tmp_path)
    rec, reused, folder = store.run("matrix", "fem")
    assert not reused and rec.trs_mpa == 990.0 and len(calls) == 1
    assert (folder / "result.json").is_file() and (folder / "key.json").is_file()
    assert not (folder / ".dtrs-staging").exists()
    assert ResultRecord.load(folder / "result.json").versions["code_hash"] == "c" * 16
    again, reused, _ = store.run("matrix", "fem")
    assert reused and again.trs_mpa == 990.0 and len(calls) == 1
