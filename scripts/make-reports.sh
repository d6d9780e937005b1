#!/usr/bin/env bash
# Regenerate the committed reports: reports/paper (the paper's run) and reports/robustness
# (the shipped robustness campaign, with a rare-event estimate at the recommended threshold, a
# worst-case search per detector, and Sobol indices of the peak ratio and of the PI observer's
# friction-fault latency at its tuned threshold; about 5 minutes on 2 cores). Results go to out/
# (ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
run() { cargo run --release --quiet -- "$@"; }
run simulate campaigns/paper.toml --out out/paper
run report out/paper --out reports/paper
run campaign campaigns/robustness.toml --out out/robustness --force
worst=()
for detector in pi fo eq10_reduced eq10_full; do
    run worst-case campaigns/robustness.toml --detector "$detector" \
        --out "out/robustness-worst-$detector" --force
    worst+=(--worst "out/robustness-worst-$detector")
done
# The rare-event estimate at the recommended threshold, with a second chain from the worst case.
run rare campaigns/robustness.toml --detector eq10_reduced --gamma 1 --runs-per-level 1000 \
    --final-runs 10000 --seed 11 --start out/robustness-worst-eq10_reduced \
    --out out/robustness-rare-eq10r --force
run sensitivity campaigns/robustness.toml --out out/robustness-sobol-peak --force
run sensitivity campaigns/robustness.toml --objective latency --fault friction --gamma 1.5 \
    --detector pi --out out/robustness-sobol-friction --force
run report out/robustness --out reports/robustness --max-false-alarm 0.01 \
    --rare out/robustness-rare-eq10r "${worst[@]}" \
    --sensitivity out/robustness-sobol-peak --sensitivity out/robustness-sobol-friction
