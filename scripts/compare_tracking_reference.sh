#!/usr/bin/env bash
# Cross-checks pnp_eval's tracking metrics against the numpy re-implementation of the devkit
# (scripts/nusc_track_reference.py) on generated results files (scripts/make_tracking_results.py:
# the ground truth, and files with ties, gaps, switches, fragments, false tracks, unreachable
# recalls), with the devkit's interpolation and the corrected one, and HOTA (its --hota). Prints the largest difference
# per file; exits non-zero above 1e-9. Run by hand (Debian's python3-numpy and python3-scipy:
# scripts/setup.sh --with-torch); the tests never run it.
#   scripts/compare_tracking_reference.sh [DATAROOT] [VERSION] [SPLIT]   (default: datasets/synth v1.0-synth synth_val)
set -euo pipefail
cd "$(dirname "$0")/.."
root="${1:-datasets/synth}" version="${2:-v1.0-synth}" split="${3:-synth_val}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
worst=0
for case in gt:1 gtvis:1 mixed:1 mixed:2 lowrecall:3 tiny:4 nasty:5; do
  mode=${case%:*} seed=${case#*:}
  /usr/bin/python3 scripts/make_tracking_results.py --dataroot "$root" --version "$version" --split "$split" --out "$work/r.json" \
    --seed "$seed" --mode "$mode" >/dev/null
  for flag in "" --fixed-interpolation; do
    build/bin/pnp_eval --results "$work/r.json" --dataroot "$root" --version "$version" --split "$split" --out "$work/ours" $flag >/dev/null
    /usr/bin/python3 scripts/nusc_track_reference.py --dataroot "$root" --version "$version" --split "$split" --results "$work/r.json" \
      $flag --hota >"$work/reference.json"
    diff=$(/usr/bin/python3 - "$work/ours/metrics.json" "$work/reference.json" <<'PY'
import json, math, sys
ours_all, ref_all = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
worst = 0.0
for section in ("nusc_tracking", "hota"):
  ours, ref = ours_all[section], ref_all[section]
  for c in ref:
    for k, v in ref[c].items():
        x = ours[c][k]
        if v is None or (isinstance(v, float) and math.isnan(v)):
            worst = worst if x is None else math.inf
        else:
            worst = max(worst, math.inf if x is None else abs(x - v))
print(worst)
PY
)
    printf '%-10s seed %s %-22s largest difference %s\n' "$mode" "$seed" "${flag:-(devkit interpolation)}" "$diff"
    worst=$(/usr/bin/python3 -c "print(max($worst, $diff))")
  done
done
echo "largest difference over every file: $worst"
/usr/bin/python3 -c "import sys; sys.exit(0 if $worst <= 1e-9 else 1)"
