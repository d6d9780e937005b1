#!/usr/bin/env bash
# Regenerate the committed reports: reports/paper (the paper's run) and reports/robustness
# (the shipped robustness campaign, about a minute on 2 cores). Results go to out/ (ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
run() { cargo run --release --quiet -- "$@"; }
run simulate campaigns/paper.toml --out out/paper
run report out/paper --out reports/paper
run campaign campaigns/robustness.toml --out out/robustness --force
run report out/robustness --out reports/robustness --max-false-alarm 0.01
