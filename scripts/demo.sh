#!/usr/bin/env bash
# The main job: set-up, build, then PnPNet's detector end to end on the synthetic world:
#   pnp_train --config configs/synthetic_det.json   (makes datasets/synth with pnp_synth when it is
#                                                    missing, trains, checkpoints, plots the loss)
#   pnp_eval  --config ... --checkpoint ...          (every frame of synth_val; prints Table 1)
#   pnp_eval  ... --tracker kf                       (the paper's KF tracker baseline on the detector:
#                                                    Tables 1-3, FDE against recall as a PNG)
#   pnp_eval  ... --tracker kf --oracle-detections   (the same on the ground truth: checks tracker
#                                                    and metrics together)
# and a look at the data (check, one rendered frame). PnPNet's learned tracker and forecaster
# arrive with their issue.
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
echo "== the KF tracker baseline on the detector's output (nuScenes tracking metrics, system metrics with forecasts)"
build/bin/pnp_eval --config configs/synthetic_det.json --checkpoint "$(ls "$run"/checkpoints/step_*.h5 | tail -1)" --tracker kf --out "$run/eval_kf"
echo
echo "== the KF tracker on oracle detections (the ground truth with LiDAR points)"
build/bin/pnp_eval --config configs/synthetic_det.json --oracle-detections --tracker kf --out "$run/eval_oracle_kf"
echo
echo "== outputs: $run/metrics.jsonl, $run/loss.png, $run/checkpoints/, $run/eval/, $run/eval_kf/ (results_nusc_track.json, fde_vs_recall_car.png), $run/eval_oracle_kf/"
echo "== not built yet: PnPNet's learned tracker and forecaster (the next issue)"
