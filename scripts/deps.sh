#!/usr/bin/env bash
# System packages the build needs and a fresh machine may lack: cmake (Rerun's aws-lc-sys),
# fontconfig headers (plotters' fonts), and Python's venv module for the tests' readers (Debian
# and Ubuntu ship it apart). Installed with apt-get when running as root.
set -euo pipefail
missing=""
command -v cmake >/dev/null || missing="$missing cmake"
[ -e /usr/include/fontconfig/fontconfig.h ] || missing="$missing libfontconfig1-dev"
python3 -c "import ensurepip, venv" 2>/dev/null || missing="$missing python3-venv"
[ -z "$missing" ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  apt-get update -qq && apt-get install -y -qq $missing
else
  echo "hil: the build needs:$missing (install them with your package manager)" >&2
  exit 2
fi
