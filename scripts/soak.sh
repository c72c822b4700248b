#!/usr/bin/env bash
# Soak: a real-time loop at 1 kHz with the logger and the viewer bridge (Rerun file) for
# SECONDS (default 600), sampling every process's resident memory once a second. Passes when
# no sample was lost and no process grew by more than 20 % + 8 MiB between the first quarter
# of the run and its end. CI runs `scripts/soak.sh 30`.
#   scripts/soak.sh [SECONDS]
set -euo pipefail
seconds="${1:-600}"
out="$(mktemp -d /tmp/hil-soak.XXXXXX)"
echo "soak: ${seconds} s at 1 kHz, logger and viewer bridge; run in $out"
hil up --plant sim --mode realtime --rate-hz 1000 --scenario p2p --duration "$seconds" \
  --loop "soak$$" --rrd "$out/run.rrd" --out "$out" --quiet &
up=$!
rss_of() { # prints "name rss_kib" for every process of this run
  for p in /proc/[0-9]*; do
    cmdline="$( { tr '\0' ' ' < "$p/cmdline"; } 2> /dev/null || true)"
    if [[ "$cmdline" == *"$out/loop.toml"* ]]; then
      name="$(basename "${cmdline%% *}")"
      awk -v n="$name" '/^VmRSS:/ {print n, $2}' "$p/status" 2>/dev/null || true
    fi
  done
}
: > "$out/rss.txt"
t=0
while kill -0 "$up" 2> /dev/null; do
  rss_of | sed "s/^/$t /" >> "$out/rss.txt"
  sleep 1
  t=$((t + 1))
done
wait "$up"
python3 - "$out" "$seconds" <<'PY'
import json, sys, collections, os
out, seconds = sys.argv[1], int(sys.argv[2])
s = json.load(open(f"{out}/summary.json"))
rss = collections.defaultdict(list)
for line in open(f"{out}/rss.txt"):
    t, name, kib = line.split()
    rss[name].append((int(t), int(kib)))
ok = s["lost"] == 0 and s["ticks"] == seconds * 1000
print(f"ticks {s['ticks']}  lost {s['lost']}  deadline misses {s['deadline_misses']}  "
      f"wake p99 {s['wake_lateness_ns']['p99_ns']/1e3:.0f} us  "
      f"mcap {os.path.getsize(out + '/run.mcap')/1e6:.1f} MB  rrd {os.path.getsize(out + '/run.rrd')/1e6:.1f} MB")
quarter = seconds // 4
for name, samples in sorted(rss.items()):
    early = [k for t, k in samples if t <= max(quarter, 2)]
    if not early:
        continue
    first, last, peak = early[-1], samples[-1][1], max(k for _, k in samples)
    bounded = last <= first * 1.2 + 8192
    ok &= bounded
    print(f"  {name:18} rss at {max(quarter, 2):>3} s {first/1024:7.1f} MiB, at end {last/1024:7.1f} MiB, "
          f"peak {peak/1024:7.1f} MiB {'' if bounded else ' GREW'}")
print("soak: " + ("passed" if ok else "FAILED"))
sys.exit(0 if ok else 1)
PY
