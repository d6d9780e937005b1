#!/usr/bin/env bash
# What each of the ways `campaigns/robustness.toml` and `campaigns/tune.toml` differ from
# `campaigns/bench.toml` costs, one at a time: variants of the three files that change one
# thing each (the load's `alpha`, the threshold grid, the detectors), their user CPU on one
# thread, all on the first core, the variants in turns round after round (as
# `scripts/cpu-turns.sh` takes builds), Parquet written. Prints each variant's minimum and
# median CPU over the rounds, its CPU over `bench.toml`'s (minimum over minimum), and what it
# adds to `bench.toml`'s in units of `bench.toml`'s CPU: issue 14's 0.8x target allows a
# campaign 1.25 of `bench.toml`'s CPU, so 0.25 added in all.
#
#   scripts/campaign-factors.sh BUILD RUNS ROUNDS
#   scripts/campaign-factors.sh target/release/eha-mc 1000 5
#
# The variants are made from the shipped files by editing lines ([decision] is the last
# section of each; `alpha` and `builtin` are one line each), in a temporary folder removed at
# the end. Needs taskset (util-linux) and GNU time at /usr/bin/time.
set -euo pipefail

if [ $# -ne 3 ]; then
    echo "usage: $0 BUILD RUNS ROUNDS" >&2
    exit 2
fi
bin=$1 runs=$2 rounds=$3
. "$(dirname "$0")/checks.sh"
require_tools taskset /usr/bin/time
require_builds "$bin"
shipped="$(dirname "$0")/../campaigns"
require_campaigns "$shipped/bench.toml" "$shipped/robustness.toml" "$shipped/tune.toml"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
alpha='alpha = { dist = "uniform", min = 0.9, max = 1.1 }'
two='builtin = ["pi", "fo"]'
four='builtin = ["pi", "fo", "eq10_reduced", "eq10_full"]'
# Everything before a file's [decision], and its [decision] to the end.
head_of() { sed '/^\[decision\]/,$d' "$shipped/$1.toml"; }
grid_of() { sed -n '/^\[decision\]/,$p' "$shipped/$1.toml"; }
set_line() { sed "s/^$1 = .*/$2/" "$3"; }
cp "$shipped/bench.toml" "$work/bench.toml"
set_line alpha "$alpha" "$work/bench.toml" >"$work/bench+alpha.toml"
{ head_of bench; grid_of tune; } >"$work/bench+tune-grid.toml"
{ head_of bench; grid_of robustness; } >"$work/bench+robustness-grid.toml"
sed "s/^\[detectors\]$/[detectors]\n$four/" "$work/bench.toml" >"$work/bench+4-detectors.toml"
cp "$shipped/robustness.toml" "$work/robustness.toml"
set_line alpha 'alpha = 1.0' "$work/robustness.toml" >"$work/robustness-alpha.toml"
set_line builtin "$two" "$work/robustness.toml" >"$work/robustness-2-detectors.toml"
set_line alpha 'alpha = 1.0' "$work/robustness-2-detectors.toml" >"$work/robustness-2-detectors-alpha.toml"
cp "$shipped/tune.toml" "$work/tune.toml"
set_line alpha 'alpha = 1.0' "$work/tune.toml" >"$work/tune-alpha.toml"
variants="bench bench+alpha bench+tune-grid bench+robustness-grid bench+4-detectors
    robustness-2-detectors-alpha robustness-2-detectors robustness-alpha robustness
    tune-alpha tune"
# Each edit must have taken: a variant that is its source file unchanged measures nothing.
for v in $variants; do
    [ "$v" = bench ] || [ "$v" = robustness ] || [ "$v" = tune ] && continue
    base=${v%%[+-]*}
    if cmp -s "$work/$v.toml" "$work/$base.toml"; then
        echo "$0: the edit for $v changed nothing in $base.toml" >&2
        exit 1
    fi
done

for round in $(seq "$rounds"); do
    for v in $variants; do
        taskset -c 0 env RAYON_NUM_THREADS=1 /usr/bin/time -o "$work/time" -f %U \
            "$bin" campaign "$work/$v.toml" --runs "$runs" --out "$work/out" --force \
            >/dev/null 2>"$work/err" || { cat "$work/err" >&2; exit 1; }
        cpu=$(tail -n 1 "$work/time")
        echo "round $round: $v $cpu s"
        echo "$cpu" >>"$work/cpu.$v"
    done
done
stat() { sort -n "$work/cpu.$1" | awk '{ v[NR] = $1 } END { print v[1], v[int((NR + 1) / 2)] }'; }
read -r bench_min _ <<<"$(stat bench)"
echo "variant: min, median CPU (s); CPU over bench.toml's (min/min); added, in bench.toml's CPU"
for v in $variants; do
    read -r min median <<<"$(stat "$v")"
    awk -v v="$v" -v a="$min" -v m="$median" -v b="$bench_min" \
        'BEGIN { printf "%-30s %5.2f %5.2f   %4.2f   +%4.2f\n", v, a, m, a / b, a / b - 1 }'
done
