#!/usr/bin/env bash
# The data tools end to end: pnp_synth writes a small dataset, pnp_data check / info / cloud /
# render / loader work on it, and bad input (a missing table, a truncated LiDAR file, an unknown
# split, a missing dataset) stops each tool with its message and a non-zero exit.
#   test_data_tools.sh BIN_DIR
set -uo pipefail
bin="$1"
source "$(dirname "$0")/lib.sh"

"$bin/pnp_synth" --out "$work/d" --scenes 2 --seconds 3 --seed 1 --quiet >"$work/synth.json" || fail "pnp_synth"
grep -q '"scenes": 2' "$work/synth.json" || fail "pnp_synth summary: $(cat "$work/synth.json")"
"$bin/pnp_data" check --dataroot "$work/d" --version v1.0-synth | grep -q "^ok: " || fail "check of a clean dataset"
"$bin/pnp_data" info --dataroot "$work/d" --version v1.0-synth >"$work/info.json" || fail "info"
grep -q '"synth_train": 1' "$work/info.json" || fail "info splits: $(cat "$work/info.json")"
file="$(ls "$work/d/samples/LIDAR_TOP/" | head -1)"
"$bin/pnp_data" cloud "$work/d/samples/LIDAR_TOP/$file" | grep -q '"points": ' || fail "cloud"
"$bin/pnp_data" render --dataroot "$work/d" --version v1.0-synth --scene synth-0000 --frame 3 --out "$work/f.png" >/dev/null || fail "render"
[[ -s "$work/f.png" ]] || fail "render wrote no PNG"
"$bin/pnp_data" loader --dataroot "$work/d" --version v1.0-synth --split synth_train --clips 2 --length 2 | grep -q frames_per_s || fail "loader"

expect_fail "unknown split 'nope'" "$bin/pnp_data" loader --dataroot "$work/d" --version v1.0-synth --split nope --clips 1
expect_fail "nuScenes version folder not found" "$bin/pnp_data" info --dataroot "$work/none" --version v1.0-synth
expect_fail "no scene named 'x'" "$bin/pnp_data" render --dataroot "$work/d" --version v1.0-synth --scene x --frame 0 --out "$work/g.png"
cp -r "$work/d" "$work/bad"
truncate -s -3 "$work/bad/samples/LIDAR_TOP/$file"
expect_fail "not a multiple of 20" "$bin/pnp_data" check --dataroot "$work/bad" --version v1.0-synth
expect_fail "not a multiple of 20" "$bin/pnp_data" cloud "$work/bad/samples/LIDAR_TOP/$file"
cp -r "$work/d" "$work/flip"
second="$(ls "$work/flip/sweeps/LIDAR_TOP/" | head -1)"
printf '\xff\xff\xff\xff' | dd of="$work/flip/sweeps/LIDAR_TOP/$second" bs=1 seek=48 conv=notrunc status=none  # a NaN
expect_fail "non-finite value at point 2" "$bin/pnp_data" check --dataroot "$work/flip" --version v1.0-synth
expect_fail "non-finite value in column 2" "$bin/pnp_data" cloud "$work/flip/sweeps/LIDAR_TOP/$second"
printf '#' | dd of="$work/flip/v1.0-synth/scene.json" bs=1 seek=0 conv=notrunc status=none  # the opening '[' flipped
expect_fail "scene.json: malformed JSON at byte 1" "$bin/pnp_data" info --dataroot "$work/flip" --version v1.0-synth
rm "$work/bad/v1.0-synth/log.json"
expect_fail "table missing" "$bin/pnp_data" check --dataroot "$work/bad" --version v1.0-synth
expect_fail "nuScenes table missing" "$bin/pnp_data" info --dataroot "$work/bad" --version v1.0-synth

if [[ $failures -gt 0 ]]; then echo "$failures failure(s)"; exit 1; fi
echo "data tools: all checks passed"
