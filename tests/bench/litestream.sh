#!/usr/bin/env bash
# Throughput of a running server with and without Litestream replicating its database to a
# file replica, alternating (without, with, without, with, ...), so that both meet the same
# phases of a shared machine:
#   ./tests/bench/litestream.sh [RUNS] [PARTICIPANTS] [SECONDS]     (defaults 3, 64, 5)
# FIRST=with starts each pair with replication, to see whether the order favours either.
# Each run: a fresh database in a folder of its own, `coteach serve` on CPU 0 (Litestream
# beside it on the same CPU, as on the study's machine), `coteach bench load --url` in steady
# state on CPU 1. After a run with replication the replica is restored and its turns counted
# against the served database's. Needs target/release/coteach (cargo build --release) and
# `litestream` on PATH or in target/py/bin (tests/run.sh installs it).
set -euo pipefail
cd "$(dirname "$0")/../.."
runs=${1:-3}; n=${2:-64}; seconds=${3:-5}
order="without with"; [ "${FIRST:-without}" = with ] && order="with without"
bin=$PWD/target/release/coteach
litestream=$(command -v litestream || echo "$PWD/target/py/bin/litestream")
[ -x "$bin" ] || { echo "no $bin: cargo build --release first" >&2; exit 1; }
[ -x "$litestream" ] || { echo "no litestream on PATH or in target/py/bin: tests/run.sh installs it" >&2; exit 1; }
python=$(command -v python3)
token=bench-admin-token-0123456789
work=$(mktemp -d)
server=""; replicator=""
stop() { for p in $replicator $server; do kill "$p" 2>/dev/null && wait "$p" 2>/dev/null || true; done; server=""; replicator=""; }
trap 'stop; rm -rf "$work"' EXIT
turns() { "$python" -c 'import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); print(c.execute("PRAGMA integrity_check").fetchone()[0], c.execute("SELECT COUNT(*) FROM turns").fetchone()[0])' "$1"; }

echo "litestream.sh: $runs x ($order Litestream), N = $n, $seconds s steady state; $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg); $("$litestream" version)"
printf '%-16s %5s %8s %9s %10s %7s %7s %11s %s\n' replication run turns turns/s requests/s p50_ms p99_ms cpu_ms/turn replica
for i in $(seq 1 "$runs"); do
  for mode in $order; do
    dir=$work/$mode-$i; mkdir -p "$dir/replica"; cp study.toml "$dir/study.toml"
    COTEACH_DB=$dir/coteach.db COTEACH_BUNDLE=$dir/teaching.json COTEACH_STUDY=$dir/study.toml \
      COTEACH_ADMIN_TOKEN=$token COTEACH_BIND=127.0.0.1:0 COTEACH_CREATE_PER_MINUTE=1000000 \
      taskset -c 0 "$bin" serve >"$dir/serve.out" 2>"$dir/serve.err" &
    server=$!
    for _ in $(seq 1 600); do grep -q '^listening on ' "$dir/serve.out" 2>/dev/null && break; sleep 0.1; done
    url=$(sed -n 's/^listening on //p' "$dir/serve.out")
    [ -n "$url" ] || { echo "the server did not start:" >&2; cat "$dir/serve.err" >&2; exit 1; }
    if [ "$mode" = with ]; then
      COTEACH_DB=$dir/coteach.db LITESTREAM_REPLICA_DIR=$dir/replica \
        taskset -c 0 "$litestream" replicate -config docs/examples/litestream-file.yml >"$dir/litestream.log" 2>&1 &
      replicator=$!
      for _ in $(seq 1 300); do [ -n "$(find "$dir/replica" -name '*.ltx' -print -quit)" ] && break; sleep 0.1; done
    fi
    taskset -c 1 "$bin" bench load --participants "$n" --seconds "$seconds" --url "$url" --study "$dir/study.toml" \
      --admin-token "$token" --server-pid "$server" >"$dir/bench.out" 2>&1 || { cat "$dir/bench.out" >&2; exit 1; }
    stop
    replica=""
    if [ "$mode" = with ]; then
      "$litestream" restore -o "$dir/restored.db" "file://$dir/replica" >/dev/null 2>&1
      replica="restored: $(turns "$dir/restored.db") turns, served: $(turns "$dir/coteach.db") turns"
    fi
    # The steady-state row: N participants finished turns window_s turns/s requests/s p50 p99 max errors lost.
    row=$(awk -v n="$n" '$1 == n && NF == 12 { print; exit }' "$dir/bench.out")
    cpu=$(awk '/^server CPU/ { getline; getline; print $3; exit }' "$dir/bench.out")
    read -r _ _ _ t _ tps rps p50 p99 _ errors lost <<<"$row"
    [ "$errors $lost" = "0 0" ] || { echo "errors $errors, lost $lost:" >&2; cat "$dir/bench.out" >&2; exit 1; }
    printf '%-16s %5s %8s %9s %10s %7s %7s %11s %s\n' "$mode" "$i" "$t" "$tps" "$rps" "$p50" "$p99" "$cpu" "$replica"
  done
done
