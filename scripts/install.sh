#!/usr/bin/env bash
# Builds the hil binaries (release profile) and links them into a directory on PATH
# (HIL_BIN_DIR, default ~/.cargo/bin). `hil up` finds the process binaries beside itself.
#
# In two parts, so that a new machine reaches a running loop early: first, in the foreground,
# the binaries of a loop on one host (hil, plant, controller, reference generator, logger);
# then the rest — the drive bridge (EtherCAT's ethercrab), the gateway (Zenoh), the viewer
# bridge (Rerun's tree, most of the build), the bench and the lab's commands (plots,
# identification) — in the background, logged, so that
# `./scripts/install.sh && hil up --plant sim` runs the loop while they build.
#
#   install.sh               the loop's binaries, then the rest in the background
#   install.sh --foreground  both parts here, in order (what a script that goes on wants)
#   install.sh --wait        waits for a background part to finish, and exits with its status
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hil-target}"
# One build directory outside the work tree, shared with the tests and CI (.ci/run), so that
# the viewer bridge's rerun dependency is built once per machine, not once per checkout.
target="$CARGO_TARGET_DIR"
bindir="${HIL_BIN_DIR:-$HOME/.cargo/bin}"
# Where `hil` looks for the state of a background part (beside the build it makes).
log="$target/hil-install.log"
status="$target/hil-install.status"
lock="$target/hil-install.lock"
loop_bins=(hil hil-plant hil-ctrl hil-refgen hil-logger)
rest_bins=(hil-drive-bridge hil-gateway hil-viewer-bridge hil-bench hil-lab)

link() {
  for bin in "$@"; do
    ln -sf "$(realpath "$target/release/$bin")" "$bindir/$bin"
  done
}

build() {
  cargo build --release $(printf -- '--bin %s ' "$@") || return
  link "$@"
}
# The rest, and the library that every FMU `hil export-fmu` writes carries (hil-lab finds it
# beside itself).
build_rest() {
  build "${rest_bins[@]}" || return
  cargo build --release -p hil-fmu-plant || return
  link libhil_fmu_plant.so
}

wait_for_rest() {
  [ -f "$status" ] || { echo "hil: no background part of an install here ($status)" >&2; exit 1; }
  if [ "$(cat "$status")" = running ]; then
    echo "hil: waiting for the install's background part (log: $log)" >&2
    flock "$lock" true
  fi
  code="$(cat "$status")"
  case "$code" in
    0) echo "hil: the install is finished: every binary is linked into $bindir" >&2 ;;
    running) echo "hil: the install's background part was killed before it finished; run ./scripts/install.sh again (log: $log)" >&2; exit 1 ;;
    *) echo "hil: the install's background part failed (exit $code); see $log" >&2; exit "$code" ;;
  esac
}

mode="${1:-}"
case "$mode" in
  "" | --foreground | --rest) ;;
  --wait) wait_for_rest; exit 0 ;;
  *) echo "install.sh: unknown option $mode (--foreground, --wait)" >&2; exit 2 ;;
esac

if [ "$mode" = --rest ]; then
  # The background part: the lock is inherited from the part that started it.
  code=0
  build_rest || code=$?
  echo "$code" >"$status"
  [ "$code" = 0 ] && echo "hil: the install is finished: every binary is linked into $bindir"
  exit "$code"
fi

./scripts/deps.sh
mkdir -p "$bindir" "$target"
# A background part still building holds the build directory; this one waits for it.
build "${loop_bins[@]}"
if [ "$mode" = --foreground ]; then
  echo "hil: the loop's binaries are linked into $bindir; building the drive bridge, the gateway, the viewer bridge (Rerun), the bench and the lab next" >&2
  build_rest
  echo 0 >"$status"
  echo "hil: every binary is linked into $bindir" >&2
  exit 0
fi
# The lock is taken here and inherited by the background part, which holds it until it ends:
# `--wait` and the test command cannot miss a part that has not started yet.
exec 9>"$lock"
flock 9
echo running >"$status"
setsid "$0" --rest </dev/null >"$log" 2>&1 &
exec 9>&-
cat >&2 <<EOF
hil: the loop's binaries are linked into $bindir: \`hil up --plant sim\` works now.
hil: the drive bridge, the gateway, the viewer bridge (Rerun), the bench and the lab are building in the background
hil: (log: $log; \`./scripts/install.sh --wait\` waits for them; the tests wait by themselves).
EOF
