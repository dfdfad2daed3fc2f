"""Model Exchange in two hosts at the tolerances hosts use: max |df| against the
converged reference, CVode steps and right-hand-side evaluations, per protocol.

    .venv/bin/python benchmarks/me_hosts.py [--fmu build/muscle.fmu]

Hosts: fmpy.simulate_fmu (CVode, re-initialised at every event) for the error;
the fmusim-like host of tests/cvode_host.py for the error and the counts (the
"fmpy" policy of that host gives fmpy's counts).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import fmpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from cvode_host import simulate_me  # noqa: E402

from muscle_fmu.fmu.build import build  # noqa: E402
from muscle_fmu.fmu.run import simulate_fmu  # noqa: E402
from muscle_fmu.model import reference_files  # noqa: E402
from muscle_fmu.model.protocols import load_all  # noqa: E402
from muscle_fmu.model.traces import Trace  # noqa: E402

TOLERANCES = (1e-6, 1e-5, 1e-4, 1e-3)


def max_df(tr: Trace, ref: Trace) -> float:
    return float(np.max(np.abs(np.interp(ref.time, tr.time, tr["f"]) - ref["f"])))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu")
    ap.add_argument("--protocols", help="comma-separated protocol names (default: all)")
    args = ap.parse_args()
    wanted = args.protocols.split(",") if args.protocols else None
    fmu = Path(args.fmu) if args.fmu else build()
    print(f"{'protocol':24s} {'rtol':>6s} {'fmpy |df| N':>12s} {'fmusim |df| N':>13s} "
          f"{'steps':>6s} {'rhs':>6s} {'fmpy steps':>10s} {'fmpy rhs':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        unzipped = fmpy.extract(str(fmu), unzipdir=tmp)
        for p in load_all().values():
            if wanted and p.name not in wanted:
                continue
            ref = Trace.read_csv(reference_files.path_for(p.name))
            for rtol in TOLERANCES:
                a = simulate_fmu(unzipped, p.settings, p.stop_time, "ModelExchange", v_ext_steps=p.v_ext,
                                 relative_tolerance=rtol)
                b, nb = simulate_me(unzipped, p.settings, p.stop_time, rtol, "fmusim", v_ext_steps=p.v_ext)
                _, nc = simulate_me(unzipped, p.settings, p.stop_time, rtol, "fmpy", v_ext_steps=p.v_ext)
                print(f"{p.name:24s} {rtol:6.0e} {max_df(a, ref):12.2e} {max_df(b, ref):13.2e} "
                      f"{nb['steps']:6d} {nb['rhs']:6d} {nc['steps']:10d} {nc['rhs']:8d}", flush=True)


if __name__ == "__main__":
    main()
