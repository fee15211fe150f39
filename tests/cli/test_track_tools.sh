#!/usr/bin/env bash
# PnPNet's tools end to end on a tiny model: pnp_train (detector phase, then clips through the
# online loop), pnp_track (a JSON line per frame with tracks and forecasts, PNG renders and a
# GIF), pnp_eval on the PnPNet checkpoint and with --tracker kf; bad input (an unknown scene, a
# checkpoint of another grid) stops each tool with its message and a non-zero exit; each record
# names its build (RUN/build.json, metrics.json's "build", --build-info, make_report.py --check).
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
# Every record names the code that made it (train/build_info.h, Note [Records name their code] in
# scripts/make_report.py): the training's build.json, the evaluation's "build", and --build-info.
src="$(cd "$(dirname "$0")/../.." && pwd)"
commit="$(git -C "$src" rev-parse HEAD 2>/dev/null || echo unknown)"
python3 - "$work/run/build.json" "$work/e/metrics.json" "$commit" <<'PY' || fail "build.json or metrics.json's build"
import json, sys
starts = json.load(open(sys.argv[1]))["starts"]
assert len(starts) == 1 and starts[0]["first_step"] == 0, starts
for b in (starts[0]["build"], json.load(open(sys.argv[2]))["build"]):
    assert b["commit"] == sys.argv[3] and b["build_type"] and b["version"] and isinstance(b["dirty"], bool), b
PY
"$bin/pnp_eval" --build-info | grep -q "^pnp_eval [0-9.]*, commit ${commit:0:12}" ||
  fail "pnp_eval --build-info: $("$bin/pnp_eval" --build-info)"
"$bin/pnp_train" --build-info | grep -q "^pnp_train [0-9.]*, commit" || fail "pnp_train --build-info"
report="$src/scripts/make_report.py"
python3 - "$work/e/metrics.json" "$work" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
for name, change in [("unknown", {"commit": "0" * 40, "dirty": False}), ("other_diff", {"dirty": True, "diff_sha256": "0" * 64}),
                     ("none", None)]:
    n = dict(m)
    if change is None:
        del n["build"]
    else:
        n["build"] = dict(m["build"], **change)
    json.dump(n, open("%s/m_%s.json" % (sys.argv[2], name), "w"))
PY
expect_fail "names no build" python3 "$report" --check "$work/m_none.json"
# A record (scripts/reproduce.sh's) names its training's builds and its evaluations'; one that starts
# from another run's checkpoint must name that run's builds too.
python3 - "$work/run/build.json" "$work/e/metrics.json" "$work" <<'PY'
import json, sys
record = {"name": "r", "train_build": json.load(open(sys.argv[1])), "evaluations": {"eval": json.load(open(sys.argv[2]))}}
json.dump(record, open(sys.argv[3] + "/record.json", "w"))
json.dump(dict(record, init_from_sha256="ab"), open(sys.argv[3] + "/record_init.json", "w"))
PY
expect_fail "the checkpoint it starts from: training from step 0: names no build" python3 "$report" --check "$work/record_init.json"
if git -C "$src" rev-parse HEAD >/dev/null 2>&1; then  # a git checkout git may read (else every commit is unknown)
  expect_fail "is not in this repository" python3 "$report" --check "$work/m_unknown.json"
  expect_fail "that this checkout does not have" python3 "$report" --check "$work/m_other_diff.json"
  # This build's own records are current, clean or not (the diff's hash is cmake's and make_report's alike).
  python3 "$report" --check "$work/e/metrics.json" || fail "make_report --check: this build's evaluation is not current"
  python3 "$report" --check "$work/run" || fail "make_report --check: this build's run folder is not current"
  python3 "$report" --check "$work/record.json" || fail "make_report --check: this build's record is not current"
fi
rm "$work/run/build.json"
expect_fail "names no build" python3 "$report" --check "$work/run"

sed 's/"size": \[0.5, 0.5, 1.0\]/"size": [0.25, 0.25, 1.0]/' "$work/c.json" >"$work/finer.json"
expect_fail "was trained with another 'voxels' section" "$bin/pnp_track" --config "$work/finer.json" --checkpoint "$ckpt" --scene synth-0001

if [[ $failures -gt 0 ]]; then echo "$failures failure(s)"; exit 1; fi
echo "track tools: all checks passed"
