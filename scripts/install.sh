#!/usr/bin/env bash
# Builds the hil binaries (release profile) and links them into a directory on PATH
# (HIL_BIN_DIR, default ~/.cargo/bin). `hil up` finds the process binaries beside itself.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/deps.sh
# One build directory outside the work tree, shared with the tests and CI (.ci/run), so that
# the viewer bridge's rerun dependency is built once per machine, not once per checkout.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hil-target}"
target="$CARGO_TARGET_DIR"
bindir="${HIL_BIN_DIR:-$HOME/.cargo/bin}"
mkdir -p "$bindir"
link() {
  for bin in "$@"; do
    ln -sf "$(realpath "$target/release/$bin")" "$bindir/$bin"
  done
}
# The loop first: the viewer bridge alone pulls Rerun's tree (most of the build), which a
# loop without --rrd or --viewer does not need.
loop_bins=(hil hil-plant hil-drive-bridge hil-ctrl hil-refgen hil-logger hil-gateway)
cargo build --release $(printf -- '--bin %s ' "${loop_bins[@]}")
link "${loop_bins[@]}"
echo "hil: the loop's binaries are linked into $bindir: \`hil up --plant sim\` works now; building the viewer bridge (Rerun) next" >&2
cargo build --release --workspace --bins
link hil-viewer-bridge
echo "hil binaries linked into $bindir"
