#!/usr/bin/env bash
# The main job: set-up, build, then PnPNet end to end on the synthetic world:
#   pnp_train --config configs/synthetic_pnpnet.json (makes datasets/synth with pnp_synth when it is
#                                                    missing; trains the detector alone first, then
#                                                    detector, tracker and forecaster on clips through
#                                                    the online loop; checkpoints, loss.png)
#   pnp_eval  --config ... --checkpoint ...          (PnPNet over every frame of synth_val: Tables 1-3,
#                                                    the tracking submission, FDE against recall)
#   pnp_eval  ... --tracker kf                       (the paper's KF tracker baseline on the same
#                                                    checkpoint's detector)
#   pnp_eval  ... --tracker kf --oracle-detections   (the KF on the ground truth: checks tracker and
#                                                    metrics together)
#   pnp_track ... --scene SCENE --render DIR         (the first val scene online: a JSON line per frame, a BEV
#                                                    picture per frame and a GIF)
# and a look at the data (check, one rendered frame).
#   scripts/demo.sh --quick        the same pipeline on a built tree in a few minutes: tiny step
#                                  counts, so its numbers mean nothing (runs/demo_quick)
#   DEMO_RUN=... scripts/demo.sh   the run folder (default runs/synthetic_pnpnet; started afresh)
set -euo pipefail
cd "$(dirname "$0")/.."

quick=0
if [[ "${1:-}" == "--quick" ]]; then quick=1; fi
config=configs/synthetic_pnpnet.json
run="${DEMO_RUN:-runs/synthetic_pnpnet}"
if [[ $quick == 1 ]]; then
  run="${DEMO_RUN:-runs/demo_quick}"
  mkdir -p "$run"
  # The same config with tiny step counts (a config lists what it changes; this one is generated).
  python3 - "$config" "$run/quick_config.json" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1]))
c["_comment"] = "scripts/demo.sh --quick: configs/synthetic_pnpnet.json with tiny step counts; its numbers mean nothing"
c["train"].update({"detector_steps": 60, "steps": 10, "clip_length": 6, "memory_frames": 2, "warmup_steps": 5, "checkpoint_every": 10})
c["data"].update({"dataroot": "datasets/synth_quick", "synth_scenes": 3, "synth_val_fraction": 0.34})  # a tiny world: 2 train scenes, 1 val
json.dump(c, open(sys.argv[2], "w"), indent=2)
EOF
  config="$run/quick_config.json"
else
  bash scripts/setup.sh
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
  # The tools alone (scripts/test.sh builds the tests and benchmarks).
  cmake --build build -j "$(nproc)" --target pnp_train_tool pnp_eval pnp_track pnp_data_tool pnp_synth
fi

echo
echo "== train PnPNet ($config: the detector first, then the whole model on clips; the config's dataset is generated first when it is missing)"
rm -rf "$run/checkpoints" "$run/metrics.jsonl"
build/bin/pnp_train --config "$config" --out "$run"
checkpoint="$(ls "$run"/checkpoints/step_*.h5 | tail -1)"
dataroot="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["data"]["dataroot"])' "$config")"
scene="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1] + "/v1.0-synth/splits.json"))["synth_val"][0])' "$dataroot")"
echo
echo "== the dataset: whole-dataset check and one frame drawn"
build/bin/pnp_data check --dataroot "$dataroot" --version v1.0-synth --skip-files
build/bin/pnp_data render --dataroot "$dataroot" --version v1.0-synth --scene "$scene" --frame 60 --out "$run/synth_frame.png"
echo
echo "== PnPNet on synth_val (every 10 Hz frame): detection AP from its tracks, tracking metrics, system metrics with its forecasts"
build/bin/pnp_eval --config "$config" --checkpoint "$checkpoint" --out "$run/eval"
echo
echo "== the KF tracker baseline on the same checkpoint's detector"
build/bin/pnp_eval --config "$config" --checkpoint "$checkpoint" --tracker kf --out "$run/eval_kf"
echo
echo "== the KF tracker on oracle detections (the ground truth with LiDAR points)"
build/bin/pnp_eval --config "$config" --oracle-detections --tracker kf --out "$run/eval_oracle_kf"
echo
echo "== one scene online (pnp_track): a JSON line per frame, a picture per frame, a GIF"
build/bin/pnp_track --config "$config" --checkpoint "$checkpoint" --scene "$scene" --render "$run/track_$scene" > "$run/track_$scene.jsonl"
echo
echo "== outputs: $run/metrics.jsonl, $run/loss.png, $run/checkpoints/, $run/eval/ (PnPNet), $run/eval_kf/, $run/eval_oracle_kf/,"
echo "   $run/track_$scene.jsonl, $run/track_$scene/ (frame_NNNN.png, $scene.gif)"
if [[ $quick == 1 ]]; then echo "== --quick: tiny step counts; the numbers above mean nothing"; fi
