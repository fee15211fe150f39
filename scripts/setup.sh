#!/usr/bin/env bash
# Installs the Debian packages PnPNet-C++ needs, when they are missing.
#   scripts/setup.sh               build and test dependencies
#   scripts/setup.sh --with-torch  also python3-torch, numpy and scipy (for scripts/make_reference.py,
#                                  bench_vs_torch.py, make_assignment_reference.py and the numpy
#                                  references nusc_ap_reference.py / nusc_track_reference.py; the
#                                  tests never need them)
set -euo pipefail

packages=(cmake g++ make python3 libeigen3-dev libhdf5-dev nlohmann-json3-dev libgtest-dev libbenchmark-dev
          libcli11-dev libstb-dev libgif-dev clang-format libopenmpi-dev openmpi-bin)
if [[ "${1:-}" == "--with-torch" ]]; then
  # OpenBLAS built on OpenMP: PyTorch then shares one thread pool (libgomp) instead of two.
  packages+=(python3-torch python3-numpy python3-scipy libopenblas0-openmp)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

echo "setup: installing ${missing[*]}"
sudo_cmd=()
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install ${missing[*]}" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
