#!/bin/sh
# Two (or three) "hosts" on one machine, for the multi-host tests and benchmarks: each its own
# network namespace, joined by veth pairs on 10.77.<n>.0/24, and each command run on a host
# gets its own IPC namespace and a private /dev/shm and TMPDIR, so that nothing passes through
# shared memory behind the network's back. Root only.
#
#   scripts/hosts.sh up TAG            # hosts TAG-target (10.77.0.1, 10.77.1.1),
#                                      # TAG-desk (10.77.0.2), TAG-rogue (10.77.1.3)
#   scripts/hosts.sh run TAG HOST CMD… # CMD on that host
#   scripts/hosts.sh link TAG down|up  # the target–desk link
#   scripts/hosts.sh down TAG
set -eu
cmd=$1; tag=$2; shift 2
ns() { echo "$tag-$1"; }
case "$cmd" in
up)
  for h in target desk rogue; do ip netns add "$(ns $h)"; ip -n "$(ns $h)" link set lo up; done
  # target <-> desk on 10.77.0.0/24, target <-> rogue on 10.77.1.0/24
  ip link add "$tag-t0" netns "$(ns target)" type veth peer name "$tag-d0" netns "$(ns desk)"
  ip -n "$(ns target)" addr add 10.77.0.1/24 dev "$tag-t0"
  ip -n "$(ns desk)" addr add 10.77.0.2/24 dev "$tag-d0"
  ip link add "$tag-t1" netns "$(ns target)" type veth peer name "$tag-r1" netns "$(ns rogue)"
  ip -n "$(ns target)" addr add 10.77.1.1/24 dev "$tag-t1"
  ip -n "$(ns rogue)" addr add 10.77.1.3/24 dev "$tag-r1"
  for l in "target $tag-t0" "desk $tag-d0" "target $tag-t1" "rogue $tag-r1"; do
    set -- $l; ip -n "$(ns $1)" link set "$2" up
  done
  # The rogue reaches the target's gateway address as any machine on the network could.
  ip -n "$(ns rogue)" route add 10.77.0.0/24 via 10.77.1.1
  ;;
run)
  host=$1; shift
  dir="${HIL_HOSTS_DIR:-/var/tmp/hil-hosts}/$tag-$host"
  mkdir -p "$dir"; chmod 700 "$dir"
  exec ip netns exec "$(ns $host)" unshare --ipc --mount --propagation private \
    sh -c 'mount -t tmpfs -o mode=1777 hil-shm /dev/shm && TMPDIR="$0" exec "$@"' "$dir" "$@"
  ;;
link)
  ip -n "$(ns target)" link set "$tag-t0" "$1"
  ;;
down)
  for h in target desk rogue; do ip netns del "$(ns $h)" 2>/dev/null || true; done
  rm -rf "${HIL_HOSTS_DIR:-/var/tmp/hil-hosts}/$tag-"*
  ;;
*) echo "usage: $0 up|run|link|down TAG …" >&2; exit 2 ;;
esac
