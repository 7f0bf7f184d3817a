"""An eval worker's memory over many episodes: peak RSS, and growth from the first tenth to the last.

Usage: python scripts/memory_growth.py [--agent fixed-threshold] [--objects 10] [--episodes 1000]
           [--suite-seed 1] [--out runs/memory/rss.csv]
Plays the episodes in this process exactly as an `xpgrl eval` worker does (one agent, one env per
object count, scenes 0..episodes-1), recording the resident set size after each. Growth compares the
median RSS of the last tenth of the episodes with that of the first tenth (after the first 10, which
load libraries and networks). Issue 13's aim: peak <= 1.5 GB, growth <= 5 %.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def rss_mb() -> float:
    """Current resident set size of this process in MB (Linux /proc)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="fixed-threshold")
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--suite-seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("runs/memory/rss.csv"))
    args = parser.parse_args()
    if args.episodes < 40:
        sys.exit("error: --episodes must be at least 40 (growth compares tenths after a 10-episode warm-up)")
    import numpy as np

    from agents.runners.evaluation import _Runner, _Setup

    args.out.parent.mkdir(parents=True, exist_ok=True)
    runner = _Runner(_Setup(args.agent, {}, args.suite_seed))
    samples: list[float] = []
    with args.out.open("w") as handle:
        handle.write("episode,rss_mb\n")
        for scene in range(args.episodes):
            runner.run(args.objects, scene)
            samples.append(rss_mb())
            handle.write(f"{scene},{samples[-1]:.1f}\n")
            handle.flush()
    runner.close()
    steady = np.array(samples[10:])
    tenth = max(1, len(steady) // 10)
    first, last = float(np.median(steady[:tenth])), float(np.median(steady[-tenth:]))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"{args.agent}, {args.objects} objects, {args.episodes} episodes: peak RSS {peak:.0f} MB, "
          f"median RSS {first:.0f} MB (episodes 10-{10 + tenth}) -> {last:.0f} MB (last {tenth}): "
          f"growth {100 * (last / first - 1):+.1f} %")


if __name__ == "__main__":
    main()
