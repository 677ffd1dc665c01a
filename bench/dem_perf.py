"""Where the DEM step's time goes, per thread and per compiled function: ``perf`` on numba's code.

    .venv/bin/python bench/dem_perf.py [--case verify-30-40-c50] [--resolution coarse] [--threads 2]
                                       [--steps 30000] [--top 25] [--out bench/dem_perf.json]

numba's machine code has no symbols that ``perf`` can see, so the child process, after the timed
steps, writes ``/tmp/perf-<pid>.map`` (perf's map of JIT code) from the names and addresses numba's
engine holds for every function it compiled or loaded from its cache. ``perf record`` samples the
child at 2 kHz with the monotonic clock, and ``perf report`` is read over the timed window only
(not the model's build or the warm-up). Each row is a share of all samples of the window, per
thread (numbered by their sample counts, so "thread 0" is the busier one, not range 0): the threads
together make 100 %. A second table splits each thread's share by library: its libgomp share is
its spinning at the region's barrier, i.e. waiting for the other thread or for the serial part.

A developer's tool, not a target check: it needs the ``perf`` program (linux-perf) and
permission to sample (``kernel.perf_event_paranoid`` <= 2 for one's own processes). Prints and
writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

from cases import atomic_write_text

_CHILD = r"""
import os, sys, time, json
import numpy as np
from cases import get_layout
from dem import params as P
from dem.virtual.common import make_simulation
case, res, nsteps = sys.argv[1], sys.argv[2], int(sys.argv[3])
doc = P.load()[0]
layout = get_layout(case)
spec = layout.specimen
pins = spec.pin_centres_mm()
sim = make_simulation(layout, doc["levels"][res], res, 0)
sim.add_circle_wall("load", np.array(pins["load"]) * 1e-3, spec.pin_radius_mm * 1e-3, (0.0, -0.05))
sim.add_circle_wall("sl", np.array(pins["support_left"]) * 1e-3, spec.pin_radius_mm * 1e-3)
sim.add_circle_wall("sr", np.array(pins["support_right"]) * 1e-3, spec.pin_radius_mm * 1e-3)
sim.threads = int(os.environ["DTRS_DEM_THREADS"])
sim.run_steps(3000)
t0 = time.monotonic()
sim.run_steps(nsteps)
t1 = time.monotonic()
from numba.core.registry import CPUDispatcher
import dem.bonds, dem.contacts, dem.integrate, dem.kick, dem.owned
names = {}
for mod in (dem.bonds, dem.contacts, dem.integrate, dem.kick, dem.owned):
    for obj in vars(mod).values():
        if isinstance(obj, CPUDispatcher):
            for cres in obj.overloads.values():
                eng = cres.library._codegen._engine
                for sym in list(eng._defined_symbols):
                    try:
                        addr = eng.get_function_address(sym)
                    except Exception:
                        addr = 0
                    if addr:
                        names[addr] = sym
addrs = sorted(names)
with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
    for k, a in enumerate(addrs):
        size = min(addrs[k + 1] - a if k + 1 < len(addrs) else 0x10000, 0x100000)
        fh.write(f"{a:x} {size:x} {names[a]}\n")
print(json.dumps({"t0": t0, "t1": t1, "us_per_step": (t1 - t0) / nsteps * 1e6, "n_particles": int(sim.n),
                  "n_bonds": int(len(sim.bi)), "n_contacts": int(len(sim.ci)), "pid": os.getpid()}))
"""


def _short(sym: str) -> str:
    """A readable name for a numba symbol: the qualified Python name read out of the mangled one
    (``_ZN`` then length-prefixed parts up to the ``B`` of numba's version tags)."""
    if not sym.startswith("_ZN"):
        return sym
    parts, k = [], 3
    while k < len(sym) and sym[k].isdigit():
        j = k
        while j < len(sym) and sym[j].isdigit():
            j += 1
        n = int(sym[k:j])
        parts.append(sym[j:j + n])
        k = j + n
    name = ".".join(p for p in parts if p != "_3cdynamic_3e")
    return "parallel region (prange body)" if "numba_parfor_gufunc" in name else (name or sym)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="verify-30-40-c50")
    ap.add_argument("--resolution", default="coarse", choices=["coarse", "default", "fine"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=30000)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "dem_perf.json"))
    args = ap.parse_args(argv)
    if shutil.which("perf") is None:
        raise SystemExit("perf (linux-perf) is not installed: this benchmark samples with it")
    if args.threads < 1 or args.steps < 1:
        raise SystemExit(f"--threads {args.threads}, --steps {args.steps}: allowed positive integers")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, DTRS_DEM_THREADS=str(args.threads), NUMBA_NUM_THREADS=str(args.threads),
               PYTHONPATH=root + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
    with tempfile.TemporaryDirectory(prefix="dem_perf_") as tmp:
        data = os.path.join(tmp, "perf.data")
        proc = subprocess.run(["perf", "record", "-F", "2000", "-k", "CLOCK_MONOTONIC", "-o", data, "--",
                               sys.executable, "-c", _CHILD, args.case, args.resolution, str(args.steps)],
                              env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"perf record failed (rc {proc.returncode}):\n{proc.stderr[-2000:]}")
        info = json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])
        rep = subprocess.run(["perf", "report", "-i", data, "--no-children", "-g", "none", "-s", "pid,sym",
                              "--time", f"{info['t0']:.6f},{info['t1']:.6f}", "--stdio"],
                             capture_output=True, text=True)
        dso = subprocess.run(["perf", "report", "-i", data, "--no-children", "-g", "none", "-s", "pid,dso",
                              "--time", f"{info['t0']:.6f},{info['t1']:.6f}", "--stdio"],
                             capture_output=True, text=True)
        try:
            os.remove(f"/tmp/perf-{info['pid']}.map")
        except OSError:
            pass
    rows = []
    for line in rep.stdout.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\d+):\S+\s+\[(.)\]\s+(.*\S)", line)
        if m:
            rows.append({"share_pct": float(m.group(1)), "tid": int(m.group(2)), "symbol": _short(m.group(4))})
    tids = sorted({r["tid"] for r in rows}, key=lambda t: -sum(r["share_pct"] for r in rows if r["tid"] == t))
    names = {t: f"thread {k}" for k, t in enumerate(tids)}
    # per thread and library: libgomp's share is the thread spinning at the region's barrier
    libs = {}
    for line in dso.stdout.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\d+):\S+\s+(.*\S)", line)
        if m and int(m.group(2)) in names:
            lib = "numba code" if m.group(3).startswith("[JIT]") else m.group(3)
            key = (names[int(m.group(2))], lib)
            libs[key] = libs.get(key, 0.0) + float(m.group(1))
    print(f"{args.case} {args.resolution}, {args.threads} thread(s): {info['n_particles']} discs, {info['n_bonds']} bonds, "
          f"{info['n_contacts']} contacts; {info['us_per_step']:.1f} us a step under perf")
    for r in rows[:args.top]:
        print(f"  {r['share_pct']:6.2f} %  {names[r['tid']]:9s} {r['symbol'][:90]}")
    print("  by library:")
    for (th, lib), pct in sorted(libs.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {pct:6.2f} %  {th:9s} {lib}")
    out = {"benchmark": "dem step profile under perf (shares of the timed window's samples)",
           "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "case": args.case,
           "resolution": args.resolution, "threads": args.threads, "steps": args.steps, **info,
           "rows": [{**r, "thread": names[r["tid"]]} for r in rows],
           "by_library": [{"thread": th, "library": lib, "share_pct": pct} for (th, lib), pct in libs.items()]}
    atomic_write_text(args.out, json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
