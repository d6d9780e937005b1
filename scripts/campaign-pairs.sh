#!/usr/bin/env bash
# The speed of campaigns against `campaigns/bench.toml`, as issue 14's targets are stated: each
# campaign right after `bench.toml`, the same build, the Parquet files written, the program's
# own runs/s; the ratio per pair, round after round, so that a drift of the host falls on both
# runs of a pair alike. Prints each pair, then per campaign the ratios' range and median.
#
#   scripts/campaign-pairs.sh BUILD RUNS ROUNDS CAMPAIGN.toml...
#   scripts/campaign-pairs.sh target/release/eha-mc 4000 3 campaigns/tune.toml campaigns/robustness.toml
#
# Threads as rayon chooses (`RAYON_NUM_THREADS` to fix them). Outputs go to a temporary folder,
# removed at the end. On a host that drifts by a quarter within minutes (`benches/README.md`),
# three rounds or more.
set -euo pipefail

if [ $# -lt 4 ]; then
    echo "usage: $0 BUILD RUNS ROUNDS CAMPAIGN.toml..." >&2
    exit 2
fi
bin=$1 runs=$2 rounds=$3
shift 3
. "$(dirname "$0")/checks.sh"
require_builds "$bin"
bench="$(dirname "$0")/../campaigns/bench.toml"
require_campaigns "$bench" "$@"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# The runs/s of one campaign, from the program's last line ("N runs (...) in T s: R runs/s ...").
speed() {
    "$bin" campaign "$1" --runs "$runs" --out "$work/out" --force >"$work/out.txt" \
        2>"$work/err" || { cat "$work/err" >&2; exit 1; }
    tail -n 1 "$work/out.txt" | sed -n 's/.* s: \([0-9]*\) runs\/s.*/\1/p'
}
for round in $(seq "$rounds"); do
    i=0
    for campaign in "$@"; do
        base=$(speed "$bench")
        this=$(speed "$campaign")
        [ -n "$base" ] && [ -n "$this" ] || { echo "$0: no runs/s in the output" >&2; exit 1; }
        ratio=$(awk -v a="$this" -v b="$base" 'BEGIN { printf "%.2f", a / b }')
        echo "round $round: bench.toml $base runs/s, $(basename "$campaign") $this runs/s, ratio $ratio"
        echo "$ratio" >>"$work/ratio.$i"
        i=$((i + 1))
    done
done
i=0
for campaign in "$@"; do
    sort -n "$work/ratio.$i" | awk -v c="$(basename "$campaign")" \
        '{ v[NR] = $1 } END { printf "%s: %.2f-%.2f of bench.toml, median %.2f over %d pairs\n", c, v[1], v[NR], v[int((NR + 1) / 2)], NR }'
    i=$((i + 1))
done
