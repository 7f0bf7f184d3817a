"""Issue 28's choice in the retraining: the seed-0 variant with the highest mean efficiency at the motion limit
on validation suite 1 (ties: mean success), the rule `xpgrl tune thresholds` uses. Prints every variant's
figures to stderr and the kept variant's name to stdout. Once stage 1's records are gone (they stay on the
machine that ran it), the kept variant is the one the shipped `xpgrl` was trained as, read from its provenance.

    python3 scripts/retraining_choice.py runs/retrain
"""

import json
import shlex
import sys
from pathlib import Path

from agents.registry import SHIPPED_CHECKPOINTS
from agents.runners.records import load_episodes
from reports.metrics import metrics
from reports.threshold_grid import ranking_key


def shipped_variant() -> str:
    """The variant name of the shipped xpgrl's training command (`beta-ml`, `beta`, `squashed-ml`, ...)."""
    words = shlex.split(json.loads((SHIPPED_CHECKPOINTS / "xpgrl" / "provenance.json").read_text())["command"])
    dist = words[words.index("--action-dist") + 1] if "--action-dist" in words else "beta"
    return dist + ("" if "--no-motions-left" in words else "-ml")


def main(folder: Path) -> str:
    rows = []
    for records in sorted(folder.glob("val-xpgrl-seed0-*")):
        per_count = metrics(load_episodes(records / "episodes.csv"), by=("objects",))
        rows.append((*ranking_key(per_count), records.name.removeprefix("val-xpgrl-seed0-"), per_count))
    if not rows:
        kept = shipped_variant()
        print(f"no val-xpgrl-seed0-* records in {folder}: the shipped xpgrl's variant, {kept}", file=sys.stderr)
        return kept
    rows.sort(key=lambda r: (r[0], r[1]), reverse=True)
    for efficiency, success, name, per_count in rows:
        print(f"{name}: mean efficiency at the limit {efficiency:.2f}, mean success {success:.1f} %, "
              f"success by count {'/'.join(f'{v:.0f}' for v in per_count.success_rate)}", file=sys.stderr)
    return rows[0][2]


if __name__ == "__main__":
    print(main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/retrain")))
