#!/usr/bin/env bash
# Runs the results-ledger grid cell by cell: METHODS x AGENTS x FAMILIES x SEEDS at PRESET.
# Finished cells (results.json present) are skipped, interrupted ones resumed, so the script can be
# rerun after a kill. SET holds extra `--set` overrides and TAG a suffix for the run folders (ablations).
# Usage:
#   METHODS="emerald none" AGENTS="sac ppo" FAMILIES="pendulum cartpole" SEEDS="0 1 2" \
#     bash benchmarks/ledger.sh benchmarks/runs
#   METHODS=emerald AGENTS=sac FAMILIES=pendulum SEEDS=0 SET="method.task_aware=false" TAG=-agnostic \
#     bash benchmarks/ledger.sh benchmarks/ablation
set -u
out=${1:-benchmarks/runs}
preset=${PRESET:-cpu}
tag=${TAG:-}
overrides=()
for o in ${SET:-}; do overrides+=(--set "$o"); done
mkdir -p "$out"
for family in ${FAMILIES:-pendulum cartpole}; do
  for seed in ${SEEDS:-0 1 2}; do
    for agent in ${AGENTS:-sac ppo}; do
      for method in ${METHODS:-emerald none}; do
        dir="$out/$method-$agent-$family-$preset-s$seed$tag"
        if [ -f "$dir/results.json" ]; then continue; fi
        if [ -f "$dir/config.yaml" ]; then
          metazoo train --resume "$dir" --quiet || echo "FAILED: $dir"
        else
          metazoo train --method "$method" --agent "$agent" --family "$family" --preset "$preset" \
            --seed "$seed" --run-dir "$dir" "${overrides[@]}" --quiet || echo "FAILED: $dir"
        fi
        [ -f "$dir/results.json" ] && echo "$(date +%H:%M:%S) done $dir"
      done
    done
  done
done
