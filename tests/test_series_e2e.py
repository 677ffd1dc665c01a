"""The series compare end to end through the CLI, with the FEM alone at coarse on a small ensemble, killed
midway and rerun: nothing finished is recomputed or lost, and the report's files and fields are there.

The series: ``random:count=3,size_um=550`` without a seed, as an ensemble of two layout seeds, and the matrix
bar: three FEM runs (about 20 s each on an idle core of this machine).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cases import ResultRecord
from compare.cli import main
from compare.store import Store

ROOT = Path(__file__).resolve().parents[1]
SERIES = "random:count=3,size_um=550"
ARGS = ["compare", SERIES, "--solver", "fem", "--resolution", "coarse", "--layout-seeds", "2", "--workers", "1",
        "--quiet"]


def _finished(store_root: Path) -> list[Path]:
    return sorted(store_root.glob("fem/*/result.json"))


@pytest.fixture(scope="module")
def killed_and_rerun(tmp_path_factory):
    out = tmp_path_factory.mktemp("series")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": "1"}
    env.pop("DTRS_STORE", None)
    proc = subprocess.Popen([sys.executable, "-m", "compare.cli", *ARGS, "--out", str(out)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    try:
        while not _finished(out / "store") and proc.poll() is None and time.time() - t0 < 600:
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)   # the CLI and its dask worker, mid-sweep
        proc.wait()
    first = _finished(out / "store")
    assert len(first) == 1, "the sweep should be killed after its first finished run"
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in first}
    code = main(ARGS + ["--out", str(out), "--json"])
    return out, before, code


@pytest.mark.slow
def test_a_killed_series_reruns_only_what_had_not_finished(killed_and_rerun):
    out, before, code = killed_and_rerun
    assert code == 0
    for p, (mtime, data) in before.items():
        assert p.stat().st_mtime_ns == mtime and p.read_bytes() == data   # the finished run is untouched
    agr = json.loads((out / "agreement.json").read_text())
    assert agr["runs"] == {"done": 2, "reused": 1, "failed": 0, "missing": 0}
    assert len(_finished(out / "store")) == 3
    # a second rerun computes nothing
    assert main(ARGS + ["--out", str(out), "--json"]) == 0
    again = json.loads((out / "agreement.json").read_text())["runs"]
    assert again == {"done": 0, "reused": 3, "failed": 0, "missing": 0}


@pytest.mark.slow
def test_series_report_files_and_fields(killed_and_rerun, capsys):
    out, _, _ = killed_and_rerun
    agr = json.loads((out / "agreement.json").read_text())
    (name,) = agr["cases"]
    c = agr["cases"][name]
    assert c["members"] == [f"{SERIES},seed=0", f"{SERIES},seed=1"] and c["random"]
    fem = c["solvers"]["fem"]
    sigma0 = agr["matrix"]["fem"]["mean"]
    assert agr["matrix"]["fem"]["basis"] == "point"
    trs = [p["trs_per_packing"][0] for p in fem["per_layout"]]
    records = [ResultRecord.load(p) for p in _finished(out / "store")]
    assert sorted(trs + [sigma0]) == sorted(r.trs_mpa for r in records)
    # D_TRS of each layout against the FEM's own matrix bar, the case's interval over the two layouts
    d = [(sigma0 - t) / sigma0 * 100 for t in trs]
    assert fem["dtrs_pct"]["mean"] == pytest.approx(sum(d) / 2) and fem["dtrs_pct"]["basis"] == "layouts"
    assert fem["dtrs_pct"]["lo"] < fem["dtrs_pct"]["mean"] < fem["dtrs_pct"]["hi"] or d[0] == d[1]
    assert fem["stiffness_n_per_mm"] > 0
    assert {v["claim"] for v in agr["verdicts"]} == {1, 2, 3, 4, 5, 6}
    assert all(v["verdict"] == "not run" for v in agr["verdicts"] if v["claim"] in (1, 2, 4))
    assert [i["id"] for i in agr["paper_inconsistencies"]][0] == "d3-d4-rows"
    md = (out / "report.md").read_text()
    assert "D_TRS" in md and "claim" in md and name in md
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3 and "<table>" in page and "src='http" not in page
    figs = {p.name for p in (out / "figures").iterdir()}
    assert {"dtrs_vs_ltotal.png", "force_other.png", "cracks_other.png", "damage_fem.png"} <= figs
    assert all((out / "figures" / f).stat().st_size > 5_000 for f in figs)
    # the store lists the three runs as current
    rows = Store.at(out).entries()
    assert len(rows) == 3 and all(e.finished and e.current for e in rows)
    assert main(["store", "ls", "--out", str(out)]) == 0
    assert "3 entries" in capsys.readouterr().out


@pytest.mark.slow
def test_results_md_from_the_store_names_its_command_its_status_and_its_figures(killed_and_rerun, tmp_path):
    """--results-md: the file names the command that made it, says the DEM did not run and why, gives a verdict
    line per claim and links figures that exist next to it; --stored-only computes nothing."""
    out, _, _ = killed_and_rerun
    md_path = tmp_path / "docs" / "results.md"
    assert main(ARGS + ["--out", str(out), "--stored-only", "--results-md", str(md_path)]) == 0
    md = md_path.read_text()
    assert f"compare {SERIES} --resolution coarse --layout-seeds 2 --solver fem --out {out}" in md
    assert "The DEM did not run for this file" in md and "packing spread" in md
    assert all(f"**Claim {k}**" in md for k in range(1, 7))
    assert "&#x27;" not in md and "K dem/fem" not in md        # plain markdown; no DEM/FEM columns without the DEM
    links = [ln.split("](")[1].rstrip(")") for ln in md.splitlines() if ln.startswith("![")]
    assert links and all((md_path.parent / link).is_file() for link in links)
    assert json.loads((out / "agreement.json").read_text())["runs"]["done"] == 0
