#!/usr/bin/env bash
# Compare the CPU builds of eha-mc take on one campaign, in turns: one thread each, all on
# the first core, one build after the other and round after round, so that a drift of the
# host falls on every build alike. Prints each build's user CPU (s) per round, its minimum and
# its median. On a quiet host the turns scatter by 2-5 %; when the rest of the host is busy
# they drift together (a build's CPU moved by half between rounds an hour apart), which the
# turns share, and `scripts/cpu-pairs.sh` (pairs at once on the two cores) is then the
# measurement.
#
#   scripts/cpu-turns.sh CAMPAIGN.toml RUNS ROUNDS BUILD...
#   scripts/cpu-turns.sh campaigns/tune.toml 1000 5 /tmp/base target/release/eha-mc
#
# BUILDs are eha-mc binaries (copy each aside before building the next: two checkouts
# sharing one CARGO_TARGET_DIR overwrite each other's crates, see benches/README.md). Outputs
# go to temporary folders, removed at the end. Needs taskset (util-linux) and GNU time at
# /usr/bin/time.
set -euo pipefail

if [ $# -lt 4 ]; then
    echo "usage: $0 CAMPAIGN.toml RUNS ROUNDS BUILD..." >&2
    exit 2
fi
campaign=$1 runs=$2 rounds=$3
shift 3
. "$(dirname "$0")/checks.sh"
require_tools taskset /usr/bin/time
require_builds "$@"
require_campaigns "$campaign"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for round in $(seq "$rounds"); do
    i=0
    for bin in "$@"; do
        RAYON_NUM_THREADS=1 /usr/bin/time -o "$work/time" -f %U taskset -c 0 \
            "$bin" campaign "$campaign" --runs "$runs" --out "$work/out" --force \
            >/dev/null 2>"$work/err" || { cat "$work/err" >&2; exit 1; }
        echo "$(cat "$work/time")" >>"$work/cpu.$i"
        echo "round $round: $bin $(cat "$work/time") s"
        i=$((i + 1))
    done
done
i=0
for bin in "$@"; do
    sort -n "$work/cpu.$i" | awk -v bin="$bin" \
        '{ v[NR] = $1 } END { printf "%s: min %.2f s, median %.2f s over %d rounds\n", bin, v[1], v[int((NR + 1) / 2)], NR }'
    i=$((i + 1))
done
