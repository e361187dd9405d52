#!/usr/bin/env bash
# servo jitter and cyclictest (rt-tests), one after the other with the same interval, priority
# and core, ROUNDS times alternated, then their p50/p99/max side by side. Needs root (or
# rtprio/memlock limits) and rt-tests (apt-get install rt-tests).
#
#   CPU=1 PRIO=80 INTERVAL=1000 DURATION=30 ROUNDS=3 deploy/jitter-vs-cyclictest.sh
#
# cyclictest's latency is the same quantity servo jitter records: clock_nanosleep(TIMER_ABSTIME)
# to the next period on CLOCK_MONOTONIC, then now - deadline. cyclictest bins it in whole
# microseconds (-h), servo jitter keeps 3 significant digits; p99 here is the smallest value with
# at least 99 % of the samples at or below it, for both.
set -euo pipefail
CPU=${CPU:-1}
PRIO=${PRIO:-80}
INTERVAL=${INTERVAL:-1000}
DURATION=${DURATION:-30}
ROUNDS=${ROUNDS:-3}
SERVO=${SERVO:-servo}
OUT=${OUT:-$(mktemp -d)}
mkdir -p "$OUT"
command -v cyclictest >/dev/null || { echo "cyclictest not found: apt-get install rt-tests" >&2; exit 2; }

echo "# $(uname -r), $(nproc) cores, cpu $CPU, SCHED_FIFO $PRIO, interval $INTERVAL us, ${DURATION} s per run, $ROUNDS rounds"
printf "%-6s %-12s %10s %10s %10s %10s %10s\n" round tool samples min_us p50_us p99_us max_us
for r in $(seq "$ROUNDS"); do
  "$SERVO" jitter --cpu "$CPU" --priority "$PRIO" --interval-us "$INTERVAL" --duration-s "$DURATION" \
    --json --quiet --hlog "$OUT/servo-$r.hlog" > "$OUT/servo-$r.json"
  python3 - "$OUT/servo-$r.json" "$r" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print("%-6s %-12s %10d %10.1f %10.1f %10.1f %10.1f" % (sys.argv[2], "servo", j["samples"], j["min_us"], j["p50_us"], j["p99_us"], j["max_us"]))
PY
  cyclictest -m -p"$PRIO" -i"$INTERVAL" -a "$CPU" -t1 -h 100000 -q -D "$DURATION" > "$OUT/cyclictest-$r.txt"
  python3 - "$OUT/cyclictest-$r.txt" "$r" <<'PY'
import sys
bins, mx, mn = [], None, None
for line in open(sys.argv[1]):
    if line.startswith("# Max Latencies:"): mx = int(line.split()[-1])
    elif line.startswith("# Min Latencies:"): mn = int(line.split()[-1])
    elif not line.startswith("#") and line.strip():
        us, n = line.split()[:2]
        bins.append((int(us), int(n)))
total = sum(n for _, n in bins)
def q(f):
    c = 0
    for us, n in bins:
        c += n
        if c >= f * total: return us
    return mx
print("%-6s %-12s %10d %10.1f %10.1f %10.1f %10.1f" % (sys.argv[2], "cyclictest", total, mn, q(0.5), q(0.99), mx))
PY
done
# Pooled over the rounds (the load of a shared machine changes from run to run).
cat "$OUT"/servo-*.hlog > "$OUT/servo-pooled.hlog"
"$SERVO" report --json "$OUT/servo-pooled.hlog" | python3 -c '
import json, sys
j = json.loads(sys.stdin.readline())
print("%-6s %-12s %10d %10.1f %10.1f %10.1f %10.1f" % ("all", "servo", j["count"], j["min"] / 1e3, j["p50"] / 1e3, j["p99"] / 1e3, j["max"] / 1e3))'
cat "$OUT"/cyclictest-*.txt | python3 -c '
import sys, collections
bins, mins, maxs = collections.Counter(), [], []
for line in sys.stdin:
    if line.startswith("# Max Latencies:"): maxs.append(int(line.split()[-1]))
    elif line.startswith("# Min Latencies:"): mins.append(int(line.split()[-1]))
    elif not line.startswith("#") and line.strip():
        us, n = line.split()[:2]; bins[int(us)] += int(n)
total = sum(bins.values())
def q(f):
    c = 0
    for us in sorted(bins):
        c += bins[us]
        if c >= f * total: return us
    return max(maxs)
print("%-6s %-12s %10d %10.1f %10.1f %10.1f %10.1f" % ("all", "cyclictest", total, min(mins), q(0.5), q(0.99), max(maxs)))'
echo "# raw results in $OUT"
