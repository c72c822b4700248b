#!/usr/bin/env bash
# Round trip and loss of the drive link: the same real-time loop (1 kHz, emps-train) through
# `hil drive-emu` over loopback (the baseline) and, as root, over a veth pair into a network
# namespace, one after the other in this run. Prints both and their ratio.
#   scripts/drive-link-bench.sh [SECONDS]
set -euo pipefail
seconds="${1:-10}"
out="$(mktemp -d /tmp/hil-drive-bench.XXXXXX)"
ns="hilbench$$"
cleanup() { ip netns delete "$ns" 2>/dev/null || true; }
trap cleanup EXIT

run() { # name, emulator prefix..., address
  local name="$1" addr="$2"; shift 2
  "$@" hil drive-emu --once --rig emps --listen "udp://$addr:0" --report "$out/$name-emu.json" \
    2> "$out/$name-emu.log" &
  local emu=$!
  for _ in $(seq 50); do grep -q "listening on" "$out/$name-emu.log" && break; sleep 0.1; done
  local url
  url="$(grep -o 'udp://[0-9.:]*' "$out/$name-emu.log" | head -1)"
  hil up --plant bridge --drive "$url" --mode realtime --scenario emps-train \
    --duration "$seconds" --loop "bench-$name" --quiet --out "$out/$name"
  wait "$emu" || true
}

run loopback 127.0.0.1
paths=(loopback)
if [ "$(id -u)" = 0 ] && ip netns add "$ns" 2>/dev/null; then
  ip link add "${ns}a" type veth peer name "${ns}b"
  ip link set "${ns}b" netns "$ns"
  ip addr add 10.232.0.1/30 dev "${ns}a"; ip link set "${ns}a" up
  ip netns exec "$ns" ip addr add 10.232.0.2/30 dev "${ns}b"
  ip netns exec "$ns" ip link set "${ns}b" up
  ip netns exec "$ns" ip link set lo up
  run veth 10.232.0.2 ip netns exec "$ns"
  paths+=(veth)
fi

python3 - "$out" "${paths[@]}" <<'PY'
import json, sys
out, paths = sys.argv[1], sys.argv[2:]
rows = {}
for p in paths:
    s = json.load(open(f"{out}/{p}/summary.json"))
    l = s["link"]
    r = l["rtt_ns"]
    rows[p] = r
    print(f"{p:9} rtt p50 {r['p50_ns']/1e3:7.1f} us  p99 {r['p99_ns']/1e3:7.1f} us  "
          f"p99.9 {r['p999_ns']/1e3:7.1f} us  max {r['max_ns']/1e3:8.1f} us | ticks {s['ticks']}  "
          f"held {l['held']} lost {l['lost']} dup {l['duplicated']} reord {l['reordered']} "
          f"late {l['late']} drive missed {l['drive_missed']}  tracking rms "
          f"{s['tracking']['rms_error']:.4e}")
if "veth" in rows:
    a, b = rows["veth"], rows["loopback"]
    print(f"veth / loopback: rtt p50 {a['p50_ns']/b['p50_ns']:.2f}, p99 {a['p99_ns']/b['p99_ns']:.2f}")
else:
    print("veth: not available (needs root and network namespaces)")
PY
echo "runs in $out"
