#!/usr/bin/env bash
# The main job: set-up, build, and run what exists. Today: the autograd framework and the layers
# (a small conv net fitted with SGD), and the data pipeline (a synthetic town written as a
# nuScenes-format dataset, checked, counted, one frame rendered, the clip loader timed).
# Training and evaluation arrive with the detection and tracking issues.
#   DEMO_DIR=... scripts/demo.sh   where the dataset goes (default: build/demo)
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)"
out="${DEMO_DIR:-build/demo}"
data="$out/synth"

echo
echo "== autograd: a small conv net fitted with SGD (build/bin/pnp_autograd_demo)"
build/bin/pnp_autograd_demo

echo
echo "== data: a synthetic town as a nuScenes dataset (4 scenes of 20 s: LiDAR at 20 Hz, keyframes at 2 Hz)"
rm -rf "$data"
build/bin/pnp_synth --out "$data" --scenes 4 --seed 0
echo "== data: the whole-dataset check (every table, token, chain and LiDAR file)"
build/bin/pnp_data check --dataroot "$data" --version v1.0-synth
echo "== data: counts"
build/bin/pnp_data info --dataroot "$data" --version v1.0-synth
echo "== data: one frame drawn (10 aggregated sweeps, boxes with heading and instance id)"
build/bin/pnp_data render --dataroot "$data" --version v1.0-synth --scene synth-0000 --frame 60 --out "$out/synth_frame.png"
echo "== data: the clip loader (5-frame clips, augmented, built on a background thread)"
build/bin/pnp_data loader --dataroot "$data" --version v1.0-synth --split synth_train --clips 10

cat <<'MSG'

== Built: autograd/ (tensors, tape, ops, gradcheck), layers/ (modules, LSTM, optimizers,
   HDF5 checkpoints), data/ (nuScenes reader, labels, multi-sweep BEV voxels, clips, cache,
   the synthetic world pnp_synth, the pnp_data tools); ctest --test-dir build runs their tests.
== What is not built yet
   - pnpnet/  backbone, detection header, tracker, forecaster                      -> issues 5+
   - train/   pnp_train and pnp_eval                                               -> issue 5
   So this command cannot yet train or evaluate; it will once those land.
MSG
