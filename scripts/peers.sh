#!/usr/bin/env bash
# Installs the peer framework `hil bench` measures beside iceoryx2: the dora-rs CLI (from PyPI,
# into a venv of its own) and the ping/pong nodes of peers/dora. Safe to run again; prints
# where everything is. hil finds the same places through HIL_PEERS_DIR and HIL_PEERS_TARGET.
#   scripts/peers.sh
set -euo pipefail

dora_version=1.1.0
peers_dir="${HIL_PEERS_DIR:-$HOME/.cache/hil-peers}"
target="${HIL_PEERS_TARGET:-$HOME/.cache/hil-target-peers}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$peers_dir/venv"

# A venv, so the CLI neither needs root nor touches the system's Python packages.
if [ ! -x "$venv/bin/python" ]; then
  mkdir -p "$peers_dir"
  python3 -m venv "$venv"
fi
# The CLI must match the nodes' dora-node-api (the same version pinned in peers/dora), so
# reinstall only when it is another version.
if [ "$("$venv/bin/dora" --version 2>/dev/null || true)" != "dora-cli $dora_version" ]; then
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "dora-rs-cli==$dora_version"
fi

# A build directory apart from the project's, so building dora (zenoh, arrow, tokio) neither
# waits for nor invalidates the workspace's; --locked keeps the versions of Cargo.lock.
CARGO_TARGET_DIR="$target" cargo build --quiet --release --locked \
  --manifest-path "$root/peers/dora/Cargo.toml"

echo "dora CLI:  $venv/bin/dora ($("$venv/bin/dora" --version))"
echo "ping node: $target/release/hil-dora-ping"
echo "pong node: $target/release/hil-dora-pong"
