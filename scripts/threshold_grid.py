"""Grid search of fixed-threshold's constant (tau1, tau2) on a validation suite; prints and writes the ranked table.

Usage: python scripts/threshold_grid.py [--tau1 0.3,0.5,0.7,0.85] [--tau2 0.3,0.5,0.7] [--objects 5,10,15,20]
           [--scenes 25] [--suite-seed 1] [--scorer analytic] [--workers N] [--out runs/threshold-grid]
Each setting is evaluated into its own folder under --out (a killed search resumes); the winner
(`reports.threshold_grid`) is the first row of grid.csv. Run it on a validation suite
(seed 1), never on the test suite (seed 0).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def floats(text: str) -> list[float]:
    values = [float(v) for v in text.split(",")]
    if not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"thresholds must lie in [0, 1], got {text}")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tau1", type=floats, default=[0.3, 0.5, 0.7, 0.85])
    parser.add_argument("--tau2", type=floats, default=[0.3, 0.5, 0.7])
    parser.add_argument("--objects", default="5,10,15,20")
    parser.add_argument("--scenes", type=int, default=25)
    parser.add_argument("--suite-seed", type=int, default=1)
    parser.add_argument("--scorer", default="analytic")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out", type=Path, default=Path("runs/threshold-grid"))
    args = parser.parse_args()
    from reports.suites import refusal

    if error := refusal(args.suite_seed, "tune on a validation suite (1)"):
        sys.exit(f"error: {error}")
    from agents.runners.evaluation import evaluate
    from reports.threshold_grid import grid_table, load_grid, setting_folder

    counts = tuple(int(n) for n in args.objects.split(","))
    for tau1 in args.tau1:
        for tau2 in args.tau2:
            options = {"tau1": tau1, "tau2": tau2, **({"scorer": args.scorer} if args.scorer != "analytic" else {})}
            print(f"tau1={tau1:g} tau2={tau2:g}", flush=True)
            evaluate("fixed-threshold", options, objects=counts, scenes=args.scenes, suite_seed=args.suite_seed,
                     workers=args.workers, out=setting_folder(args.out, tau1, tau2), progress=False)
    table = grid_table(load_grid(args.out, args.tau1, args.tau2))
    table.to_csv(args.out / "grid.csv", index=False)
    print(table.round(2).to_string(index=False))
    best = table.iloc[0]
    print(f"winner: tau1={best.tau1:g} tau2={best.tau2:g} (mean efficiency at the limit {best.mean_efficiency_at_limit:.2f})")


if __name__ == "__main__":
    main()
