#!/usr/bin/env bash
# Alternates `coteach bench load` between two builds, so that both meet the same phases of a
# shared machine: ./tests/bench/alternate.sh BASE_BINARY NEW_BINARY RUNS [bench load flags...]
# Each run is a fresh in-process server on a fresh database in a folder of its own, with the
# study file of the second round (tests/fixtures/study_round2.toml), which both builds read.
# Prints each run's table row, labelled.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 BASE_BINARY NEW_BINARY RUNS [bench load flags...]" >&2; exit 2; }
base=$(realpath "$1"); new=$(realpath "$2"); runs=$3; shift 3
study=$(realpath "$(dirname "$0")/../fixtures/study_round2.toml")
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
for i in $(seq 1 "$runs"); do
  for which in base new; do
    bin=$base; [ "$which" = new ] && bin=$new
    dir="$work/$which-$i"; mkdir -p "$dir"; cp "$study" "$dir/study.toml"
    (cd "$dir" && "$bin" bench load "$@" 2>&1) | awk -v w="$which" -v i="$i" '/^ *[0-9]+ +[0-9]/ { print w, i, $0 }'
  done
done
