#!/usr/bin/env bash
# The README's test command. It builds into the same directory as install.sh, so that it reuses
# the first command's build, and runs the tests' independent Python readers (mcap, Rerun) from
# a virtual environment of their own: a Debian or Ubuntu system Python refuses pip installs
# (PEP 668). Extra arguments go to `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/deps.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/hil-target}"
# An install whose background part still builds holds the build directory: wait for it, saying
# so (cargo would wait too, silently).
if [ "$(cat "$CARGO_TARGET_DIR/hil-install.status" 2>/dev/null)" = running ]; then
  ./scripts/install.sh --wait || true
fi
venv="${HIL_VENV:-$HOME/.cache/hil-venv}"
if [ ! -x "$venv/bin/python3" ]; then
  # System site packages: readers already installed for this Python are used as they are.
  python3 -m venv --system-site-packages "$venv"
fi
"$venv/bin/python3" -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
export PATH="$venv/bin:$PATH"
# Rerun's CLI asks to send usage data; a test machine may have no network for it.
rerun analytics disable >/dev/null 2>&1 || true
# The binaries first: the tests run them as processes, and `cargo test` builds a binary only for
# its own package's integration tests (hil-gateway, hil-drive-bridge, ... have none); the
# libraries too, for the FMU library that `hil export-fmu` packs.
cargo build --release --workspace --bins --lib
cargo test --release --workspace "$@"
