#!/usr/bin/env bash
# The main job: set-up, build, then PnPNet's detector end to end on the synthetic world:
#   pnp_train --config configs/synthetic_det.json   (makes datasets/synth with pnp_synth when it is
#                                                    missing, trains, checkpoints, plots the loss)
#   pnp_eval  --config ... --checkpoint ...          (every frame of synth_val; prints Table 1)
# and a look at the data (check, one rendered frame). Tracking and forecasting arrive with their
# issues.
#   DEMO_RUN=... scripts/demo.sh   the run folder (default runs/synthetic_det; the demo starts it afresh)
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)"
run="${DEMO_RUN:-runs/synthetic_det}"

echo
echo "== train the detector (configs/synthetic_det.json; the dataset is generated first when datasets/synth is missing)"
rm -rf "$run"
build/bin/pnp_train --config configs/synthetic_det.json --out "$run"
echo
echo "== the dataset: whole-dataset check and one frame drawn"
build/bin/pnp_data check --dataroot datasets/synth --version v1.0-synth --skip-files
build/bin/pnp_data render --dataroot datasets/synth --version v1.0-synth --scene synth-0009 --frame 60 --out "$run/synth_frame.png"
echo
echo "== evaluate on synth_val (every 10 Hz frame; nuScenes detection AP on the keyframes)"
build/bin/pnp_eval --config configs/synthetic_det.json --checkpoint "$(ls "$run"/checkpoints/step_*.h5 | tail -1)" --out "$run/eval"
echo
echo "== outputs: $run/metrics.jsonl, $run/loss.png, $run/checkpoints/, $run/eval/metrics.json, $run/eval/results_nusc_det.json"
echo "== not built yet: the tracker and the forecaster (PnPNet's tracking and prediction issues)"
