#!/usr/bin/env bash
# Runs the results-ledger grid cell by cell: METHODS x AGENTS x FAMILIES x SEEDS at PRESET.
# Finished cells (results.json present) are skipped, interrupted ones resumed, so the script can be
# rerun after a kill. Usage:
#   METHODS="emerald none" AGENTS="sac ppo" FAMILIES="pendulum cartpole" SEEDS="0 1 2" \
#     bash benchmarks/ledger.sh benchmarks/runs
set -u
out=${1:-benchmarks/runs}
preset=${PRESET:-cpu}
mkdir -p "$out"
for family in ${FAMILIES:-pendulum cartpole}; do
  for seed in ${SEEDS:-0 1 2}; do
    for agent in ${AGENTS:-sac ppo}; do
      for method in ${METHODS:-emerald none}; do
        dir="$out/$method-$agent-$family-$preset-s$seed"
        if [ -f "$dir/results.json" ]; then continue; fi
        if [ -f "$dir/config.yaml" ]; then
          metazoo train --resume "$dir" --quiet || echo "FAILED: $dir"
        else
          metazoo train --method "$method" --agent "$agent" --family "$family" --preset "$preset" \
            --seed "$seed" --run-dir "$dir" --quiet || echo "FAILED: $dir"
        fi
        [ -f "$dir/results.json" ] && echo "$(date +%H:%M:%S) done $dir"
      done
    done
  done
done
