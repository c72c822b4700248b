#!/usr/bin/env bash
# Builds the hil binaries (release profile) and links them into a directory on PATH
# (HIL_BIN_DIR, default ~/.cargo/bin). `hil up` finds the process binaries beside itself.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/deps.sh
# One build directory outside the work tree, shared with the tests and CI (.ci/run), so that
# the viewer bridge's rerun dependency is built once per machine, not once per checkout.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hil-target}"
cargo build --release --workspace --bins
target="$CARGO_TARGET_DIR"
bindir="${HIL_BIN_DIR:-$HOME/.cargo/bin}"
mkdir -p "$bindir"
for bin in hil hil-plant hil-drive-bridge hil-ctrl hil-refgen hil-logger hil-viewer-bridge hil-gateway; do
  ln -sf "$(realpath "$target/release/$bin")" "$bindir/$bin"
done
echo "hil binaries linked into $bindir"
