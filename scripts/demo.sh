#!/usr/bin/env bash
# The main job: set-up, build, and run what exists. Today that is the autograd framework and the
# layers; the synthetic dataset, training and evaluation arrive with the data, detection and
# tracking issues.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)"

echo
echo "== autograd: a small conv net fitted with SGD (build/bin/pnp_autograd_demo)"
build/bin/pnp_autograd_demo

cat <<'MSG'

== Built: autograd/ (tensors, tape, ops, gradcheck), layers/ (modules, LSTM, optimizers,
   HDF5 checkpoints) and the first of data/ (.pcd.bin reader, pose transforms, BEV voxels);
   ctest --test-dir build runs their tests.
== What is not built yet
   - data/    nuScenes table reader, multi-sweep loader, clips, pnp_synth, tools  -> issue 4
   - pnpnet/  backbone, detection header, tracker, forecaster                      -> issues 5+
   - train/   pnp_train and pnp_eval                                               -> issue 5
   So this command cannot yet make a dataset, train or evaluate; it will once those land.
MSG
