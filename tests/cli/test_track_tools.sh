#!/usr/bin/env bash
# PnPNet's tools end to end on a tiny model: pnp_train (detector phase, then clips through the
# online loop), pnp_track (a JSON line per frame with tracks and forecasts, PNG renders and a
# GIF), pnp_eval on the PnPNet checkpoint and with --tracker kf; bad input (an unknown scene, a
# checkpoint of another grid) stops each tool with its message and a non-zero exit.
#   test_track_tools.sh BIN_DIR
set -uo pipefail
bin="$1"
source "$(dirname "$0")/lib.sh"

"$bin/pnp_synth" --out "$work/d" --scenes 2 --seconds 3 --seed 1 --quiet >/dev/null || fail "pnp_synth"
cat >"$work/c.json" <<JSON
{
  "data": {"dataroot": "$work/d", "version": "v1.0-synth", "train_split": "synth_train", "val_split": "synth_val", "sweeps": 2},
  "voxels": {"x_range": [-16.0, 16.0], "y_range": [-16.0, 16.0], "z_range": [-3.0, 5.0], "size": [0.5, 0.5, 1.0]},
  "model": {"backbone": {"stem_channels": [8, 8], "scale_channels": [16, 16, 16], "cross_scale_modules": 1, "output_channels": 16,
                         "norm_groups": 4},
            "header": {"layers": 1, "channels": 16, "norm_groups": 4}},
  "tracking": {"track_length": 4, "feature_memory": 4, "heads": {"object_feature": 8, "trajectory_feature": 8}},
  "train": {"detector_steps": 3, "steps": 2, "clip_length": 4, "memory_frames": 1, "log_every": 1, "checkpoint_every": 5, "warmup_steps": 1}
}
JSON
"$bin/pnp_train" --config "$work/c.json" --out "$work/run" >/dev/null 2>&1 || fail "pnp_train"
ckpt="$work/run/checkpoints/step_00000005.h5"
[[ -s "$ckpt" ]] || fail "pnp_train wrote no final checkpoint"

"$bin/pnp_track" --config "$work/c.json" --checkpoint "$ckpt" --scene synth-0001 --render "$work/r" >"$work/t.jsonl" 2>/dev/null || fail "pnp_track"
frames="$(wc -l <"$work/t.jsonl")"
[[ "$frames" -ge 25 ]] || fail "pnp_track printed $frames lines for a 3 s scene"
python3 - "$work/t.jsonl" <<'PY' || fail "pnp_track's JSON lines"
import json, sys
for n, line in enumerate(open(sys.argv[1])):
    j = json.loads(line)
    assert j["frame"] == n and "token" in j and "timestamp" in j, j.keys()
    for t in j["tracks"]:
        assert {"id", "box_ego", "box_global", "score"} <= t.keys(), t.keys()
        assert len(t["forecast_ego"]) == 6 and len(t["forecast_global"]) == 6, t
PY
[[ -s "$work/r/frame_0000.png" ]] || fail "pnp_track --render wrote no PNG"
head -c 4 "$work/r/synth-0001.gif" | grep -q "GIF8" || fail "pnp_track --render wrote no GIF"
expect_fail "no scene named 'nowhere'" "$bin/pnp_track" --config "$work/c.json" --checkpoint "$ckpt" --scene nowhere
expect_fail "synth-0000, synth-0001" "$bin/pnp_track" --config "$work/c.json" --checkpoint "$ckpt" --scene nowhere

"$bin/pnp_eval" --config "$work/c.json" --checkpoint "$ckpt" --out "$work/e" >/dev/null 2>&1 || fail "pnp_eval on PnPNet"
"$bin/pnp_eval" --config "$work/c.json" --checkpoint "$ckpt" --tracker kf --out "$work/k" >/dev/null 2>&1 || fail "pnp_eval --tracker kf"
for d in e k; do
  python3 -c 'import json, sys; m = json.load(open(sys.argv[1])); assert "amota" in m["nusc_tracking"]["car"] and "car" in m["system"]' \
    "$work/$d/metrics.json" || fail "pnp_eval ($d) metrics.json lacks the tracking or system metrics"
  [[ -s "$work/$d/results_nusc_track.json" ]] || fail "pnp_eval ($d) wrote no tracking submission"
done
sed 's/"size": \[0.5, 0.5, 1.0\]/"size": [0.25, 0.25, 1.0]/' "$work/c.json" >"$work/finer.json"
expect_fail "was trained with another 'voxels' section" "$bin/pnp_track" --config "$work/finer.json" --checkpoint "$ckpt" --scene synth-0001

if [[ $failures -gt 0 ]]; then echo "$failures failure(s)"; exit 1; fi
echo "track tools: all checks passed"
