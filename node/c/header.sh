#!/usr/bin/env bash
# Writes include/hil_node.h anew from src/lib.rs with cbindgen (after a change of the C ABI), or
# with --check says whether it is current (exit 1 when not). cbindgen builds apart from the
# workspace, in its own directory of the build directory.
set -euo pipefail
cd "$(dirname "$0")"
target="${CARGO_TARGET_DIR:-$HOME/.cache/hil-target}/hil-node-c-header"
generated="$(mktemp)"
CARGO_TARGET_DIR="$target" cargo run --quiet --release --manifest-path header/Cargo.toml >"$generated"
if [ "${1:-}" = --check ]; then
  if cmp -s "$generated" include/hil_node.h; then
    echo "node/c/include/hil_node.h is what cbindgen makes of src/lib.rs"
  else
    diff -u include/hil_node.h "$generated" || true
    echo "node/c/include/hil_node.h is not what cbindgen makes of src/lib.rs: run node/c/header.sh" >&2
    exit 1
  fi
else
  mv "$generated" include/hil_node.h
  echo "wrote node/c/include/hil_node.h"
fi
