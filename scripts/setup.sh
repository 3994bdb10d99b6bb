#!/usr/bin/env bash
# Installs the system packages trepan needs, once; later runs only check and return at once.
# The README's commands and .ci/run call this; nothing is to be installed by hand.
#
#   fonts-dejavu-core   TrueType font for the text of plots (plotters draws text with ab_glyph)
#   libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1
#                       headless rendering without a GPU: wgpu's GL backend over EGL on llvmpipe
#   libclang-dev        bindgen, for the V4L2 camera feature (v4l2-sys-mit generates its bindings)
#   python3             scripts/module-cycles.py (the import-cycle check) and scripts/coco-ap50.py
set -euo pipefail

packages=(fonts-dejavu-core libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libclang-dev python3)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

if ! command -v apt-get >/dev/null 2>&1; then
  echo "setup: missing ${missing[*]} and no apt-get here; install them with your package manager" >&2
  exit 1
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || { echo "setup: need root (or sudo) to install ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
echo "setup: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
