#!/usr/bin/env bash
# The one retraining of every learned agent under `realistic` sensing, and the measurements and final figures
# that follow it: the commands the retraining of issues 24, 25 and 28 ran, in order, one long job at a time.
# Every `xpgrl train`, `eval`, `tune` and `analyse ppo-curve` resumes, so running a stage again continues where
# it stopped (on the same machine: run folders do not move with a session). Run it from a checkout pinned at
# the retraining commit:
#
#   bash scripts/retraining.sh all        # or one stage: stage1 | stage2 | baselines | measure | final
#                                         # measure's parts alone: grid | floor | ttl | curve
#
# The PPO agents train at e976cc9. The baselines train at d2b15b4, which differs from e976cc9 only in running
# their learning step in a child process (bit-identical runs, docs/baselines.md). `measure` and `final`
# evaluate the shipped checkpoints (agents/checkpoints/NAME), so they need no run folder of an earlier session.
# RUNS (default runs/retrain) holds everything; nothing is shipped by the script.
set -euo pipefail
cd "$(dirname "$0")/.."
T=${RUNS:-runs/retrain}
X=${XPGRL:-xpgrl}  # the CLI; e.g. "python3 -m xpgrl_cli" with PYTHONPATH at another checkout
mkdir -p "$T"
VALIDATION="--objects 5,10,15,20 --scenes 25 --suite-seed 1 --sensing realistic --workers 2"

# Stage 1 (issue 28): seed 0 of xpgrl in three variants at the full budget, each on validation suite 1.
stage1() {
  variant() {  # name, train flags...
    local name=$1; shift
    $X train --agent xpgrl --seed 0 --out "$T/xpgrl-seed0-$name" --sensing realistic "$@"
    $X eval --agent xpgrl --checkpoint "$T/xpgrl-seed0-$name/final" $VALIDATION --out "$T/val-xpgrl-seed0-$name"
  }
  variant beta-ml --motions-left --action-dist beta
  variant beta --no-motions-left --action-dist beta
  variant squashed-ml --motions-left --action-dist squashed
}

# The variant kept: the highest mean efficiency at the motion limit on validation suite 1 (ties: success),
# or, once stage 1's records are gone, the one the shipped xpgrl was trained as.
chosen() { python3 scripts/retraining_choice.py "$T"; }
C=agents/checkpoints
flags() {
  local kept; kept=$(chosen)
  case $kept in
    beta-ml) echo "--action-dist beta --motions-left" ;;
    beta) echo "--action-dist beta --no-motions-left" ;;
    squashed-ml) echo "--action-dist squashed --motions-left" ;;
    *) echo "retraining: no flags for variant '$kept'" >&2; return 1 ;;
  esac
}
# fixed-threshold's constants grid-searched under `realistic`: the first row of the grid's grid.csv, from this
# machine's run or, on a machine without it, the copy shipped with the grid's results page (GRID)
GRID=${GRID:-docs/results/threshold-grid/grid.csv}
tuned() {
  local grid=$T/threshold-grid/grid.csv
  [ -f "$grid" ] || grid=$GRID
  [ -f "$grid" ] || { echo "retraining: no threshold grid ($T/threshold-grid/grid.csv or $GRID): run the grid stage first" >&2; return 1; }
  python3 -c "import pandas as pd; r = pd.read_csv('$grid').iloc[0]; print(r.tau1, r.tau2)"
}

# Stage 2 (issues 25, 28): seeds 1 and 2 and both ablations with the kept flags; then the three baselines.
stage2() {
  local flags_kept; flags_kept=$(flags)
  for seed in 1 2; do
    $X train --agent xpgrl --seed $seed --out "$T/xpgrl-seed$seed" --sensing realistic $flags_kept
    $X eval --agent xpgrl --checkpoint "$T/xpgrl-seed$seed/final" $VALIDATION --out "$T/val-xpgrl-seed$seed"
  done
  $X train --agent xpgrl-no-nbv --seed 0 --out "$T/xpgrl-no-nbv" --sensing realistic $flags_kept
  $X train --agent xpgrl-no-pg --seed 0 --out "$T/xpgrl-no-pg" --sensing realistic $flags_kept
}
baselines() {
  for agent in vpg hierarchical mpgnet; do $X train --agent $agent --seed 0 --out "$T/$agent" --sensing realistic; done
}

# Measurements on validation suite 1 (issues 24, 25, 28), in four parts that can run in separate sessions.
# fixed-threshold's constants again under `realistic`
grid() {
  $X tune thresholds --tau1 0.05,0.15,0.3,0.5,0.7 --tau2 0.05,0.2,0.4 $VALIDATION --out "$T/threshold-grid"
}
# the floor picture (random against fixed-threshold), 100 scenes per count under both presets, and the scorer's
# in-episode AUROC and ECE
floor() {
  local pair tau1 tau2; pair=$(tuned); read -r tau1 tau2 <<< "$pair"
  for S in realistic ideal; do
    local floor="--objects 5,10,15,20 --scenes 100 --suite-seed 1 --sensing $S --workers 2"
    $X eval --agent fixed-threshold --tau1 "$tau1" --tau2 "$tau2" $floor --out "$T/floor/$S/fixed-threshold"
    $X eval --agent random $floor --out "$T/floor/$S/random"
    $X grasp-model judge --records "$T/floor/$S/fixed-threshold" --out "$T/judge/$S"
    # the room between them: fixed-threshold minus random, paired over scenes, per object count
    $X analyse final-table fixed-threshold="$T/floor/$S/fixed-threshold" random="$T/floor/$S/random" \
      --reference fixed-threshold --suite-seed 1 --out "$T/floor/$S/table"
  done
}
# what test-time learning changes: each baseline frozen and learning
ttl() {
  for B in vpg hierarchical mpgnet; do
    for MODE in frozen no-frozen; do
      $X eval --agent $B --checkpoint "$C/$B" $VALIDATION --$MODE --out "$T/ttl/$MODE/$B"
    done
    $X analyse final-table learning="$T/ttl/no-frozen/$B" frozen="$T/ttl/frozen/$B" --reference learning \
      --suite-seed 1 --out "$T/ttl/table-$B"
  done
  # the page: repeats on an unchanged scene and lift rates, frozen against learning (the report's baseline section)
  $X report --results "$T/ttl/frozen" "$T/ttl/no-frozen" --out "$T/ttl/report"
}
# a learning curve of xpgrl, every checkpoint with its threshold diagnostics: of the first seed whose run
# folder is on this machine (seed 0's was lost with stage 1's machine)
curve() {
  local run
  for run in "$T/xpgrl-seed0-$(chosen)" "$T/xpgrl-seed1" "$T/xpgrl-seed2"; do
    if [ -d "$run/checkpoints" ] || [ "$X" = echo ]; then $X analyse ppo-curve "$run" --scenes 10 --workers 2; break; fi
  done
}
measure() { grid; floor; ttl; curve; }

# Final figures: every agent on suite seed 8, 100 scenes per count, then the table paired against xpgrl.
final() {
  local E="--objects 5,10,15,20 --scenes 100 --suite-seed 8 --sensing realistic --workers 2" O=$T/test8
  local pair tau1 tau2; pair=$(tuned); read -r tau1 tau2 <<< "$pair"
  $X eval --agent xpgrl --checkpoint "$C/xpgrl" $E --out $O/xpgrl-seed0
  for seed in 1 2; do $X eval --agent xpgrl --checkpoint "$C/xpgrl-seed$seed" $E --out $O/xpgrl-seed$seed; done
  for A in xpgrl-no-nbv xpgrl-no-pg vpg hierarchical mpgnet; do
    $X eval --agent $A --checkpoint "$C/$A" $E --out $O/$A
  done
  $X eval --agent fixed-threshold --tau1 "$tau1" --tau2 "$tau2" $E --out $O/fixed-threshold
  for A in random random-any; do $X eval --agent $A $E --out $O/$A; done
  $X analyse final-table xpgrl=$O/xpgrl-seed0,$O/xpgrl-seed1,$O/xpgrl-seed2 xpgrl-no-nbv=$O/xpgrl-no-nbv \
    xpgrl-no-pg=$O/xpgrl-no-pg vpg=$O/vpg hierarchical=$O/hierarchical mpgnet=$O/mpgnet \
    fixed-threshold=$O/fixed-threshold random=$O/random random-any=$O/random-any \
    --reference xpgrl --suite-seed 8 --out "$T/final-table"
  # the baselines' untrained weights, 25 scenes per count (a check that the trained ones stand above them)
  for B in vpg hierarchical mpgnet; do
    $X eval --agent $B --untrained --objects 5,10,15,20 --scenes 25 --suite-seed 8 --sensing realistic --workers 2 \
      --out $O/untrained-$B
  done
}

case ${1:-all} in
  stage1) stage1 ;;
  stage2) stage2 ;;
  baselines) baselines ;;
  measure) measure ;;
  grid) grid ;;
  floor) floor ;;
  ttl) ttl ;;
  curve) curve ;;
  final) final ;;
  all) stage1; stage2; baselines; measure; final ;;
  *) echo "usage: bash scripts/retraining.sh [all|stage1|stage2|baselines|measure|grid|floor|ttl|curve|final]" >&2; exit 2 ;;
esac
