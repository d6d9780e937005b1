#!/usr/bin/env bash
# Compare the CPU two builds of eha-mc take on one campaign, in pairs run at the same time:
# one thread each, one on each of the first two cores, the cores swapped every other pair, so
# that both see the same load from the rest of a shared host (pairs run one after the other
# scattered by 5-15 % on a shared 2-core guest; these by about 5 %, the ratio of a build against
# a copy of itself). Prints each pair's user CPU (s) and the mean of each and their ratio.
#
#   scripts/cpu-pairs.sh OLD NEW CAMPAIGN.toml RUNS ROUNDS
#   scripts/cpu-pairs.sh /tmp/base target/release/eha-mc campaigns/tune.toml 1000 5
#
# OLD and NEW are eha-mc binaries (copy the old one aside before building the new); each
# round is two pairs. Outputs go to temporary folders, removed at the end. Needs taskset
# (util-linux) and GNU time at /usr/bin/time.
set -euo pipefail

if [ $# -ne 5 ]; then
    echo "usage: $0 OLD NEW CAMPAIGN.toml RUNS ROUNDS" >&2
    exit 2
fi
old=$1 new=$2 campaign=$3 runs=$4 rounds=$5
. "$(dirname "$0")/checks.sh"
require_tools taskset /usr/bin/time
require_builds "$old" "$new"
require_campaigns "$campaign"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

one() { # BIN CORE TAG: one thread on CORE, its user CPU into $work/TAG
    RAYON_NUM_THREADS=1 taskset -c "$2" /usr/bin/time -f "%U" -o "$work/$3" \
        "$1" campaign "$campaign" --runs "$runs" --out "$work/out-$3" --force \
        >/dev/null 2>"$work/err-$3" || { cat "$work/err-$3" >&2; exit 1; }
}

for _ in $(seq "$rounds"); do
    for swap in 0 1; do
        one "$old" "$swap" old &
        one "$new" "$((1 - swap))" new &
        wait
        echo "$(cat "$work/old") $(cat "$work/new")"
    done
done | awk '{ print "old " $1 " s  new " $2 " s  new/old " sprintf("%.3f", $2 / $1); o += $1; n += $2; k++ }
    END { printf "mean of %d pairs: old %.3f s  new %.3f s  ratio %.3f\n", k, o / k, n / k, n / o }'
