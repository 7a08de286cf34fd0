#!/usr/bin/env bash
# The project's main job: set up .venv/, then evaluate every baseline controller and the
# shipped PPO policy (runs/ppo-default) on the
# default environment (preset default, 3 cycles per episode, 20 episodes with seeds
# 0..19 — the same episodes for every controller), print the comparison table and write
# the plots and data under runs/compare/:
#   traces.png (all panels), temperature.png, austenite_fraction.png, tendon_force.png,
#   joint_angles.png, current.png — first episode, one trace per controller, T_max and
#   As/Af/Ms/Mf marked; trace_<controller>.csv; summary.json (schema: docs/controllers.md).
# Takes about half a minute on 2 cores (the optimal controller plans each distinct cycle
# once; the default env is deterministic, so its plans are reused across episodes).
# Extra arguments go to `sma-grip evaluate` (e.g. --randomize, --episodes 50).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
out=runs/compare
mkdir -p "$out"
policy=(--policy runs/ppo-default)   # the shipped PPO policy (docs/ppo.md), shown beside the baselines
.venv/bin/sma-grip evaluate --controller all "${policy[@]}" --episodes 20 --seed 0 --preset default \
  --json "$out/summary.json" --plots "$out" "$@"
echo "outputs in $root/$out/:"
echo "  plots:  traces.png temperature.png austenite_fraction.png tendon_force.png joint_angles.png current.png"
echo "  data:   summary.json trace_<controller>.csv"
