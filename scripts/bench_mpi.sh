#!/usr/bin/env bash
# Data-parallel throughput on this machine (issue 13; docs/scaling.md): training steps of
# train.batch_clips = 2 clips at the synthetic config, in three set-ups with the same two cores:
#   one process, 2 threads | one process, 1 thread | mpirun -np 2, 1 thread each
# for the detector phase (one frame a clip) and PnPNet's clips (the tracker phase of
# configs/ablations/full.json, from its detector checkpoint). Prints one row per case: the median
# steps/s, the median and largest exchange_s (seconds from the rendezvous to the summed gradient,
# the wait for the slower rank included; a window's mean) over the logged windows after the first,
# and the bytes each rank sends.
#   scripts/bench_mpi.sh [OUT_DIR]      (default runs/bench_mpi; needs build/bin/pnp_train with MPI)
# Run it on an idle machine: the set-ups share the two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/bench_mpi}"
mkdir -p "$out" && rm -rf "$out"/detector_np* "$out"/clips_np*  # only this script's run folders
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl_vader_single_copy_mechanism=none

detector="$(python3 -c 'import json; print(json.load(open("configs/ablations/full.json"))["train"]["init_from"])')"
[[ -f "$detector" ]] || { echo "bench_mpi: $detector is missing: train configs/synthetic_pnpnet.json first (scripts/reproduce.sh does)"; exit 1; }
python3 - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
c = json.load(open("configs/synthetic_pnpnet.json"))
c["train"].update({"detector_steps": 60, "steps": 1, "batch_clips": 2, "log_every": 10, "checkpoint_every": 1000})
json.dump(c, open(out + "/detector.json", "w"), indent=2)
c = json.load(open("configs/ablations/full.json"))
c["train"].update({"steps": 8, "batch_clips": 2, "log_every": 2, "checkpoint_every": 1000, "warmup_steps": 2})
json.dump(c, open(out + "/clips.json", "w"), indent=2)
EOF

# run CASE CONFIG PROCESSES THREADS
run() {
  local launcher=()
  [[ $3 -gt 1 ]] && launcher=(mpirun --bind-to none -np "$3")
  OMP_NUM_THREADS=$4 "${launcher[@]}" build/bin/pnp_train --quiet --config "$out/$2.json" --out "$out/$1" >"$out/$1.log" 2>&1 ||
    { cat "$out/$1.log"; exit 1; }
}
for phase in detector clips; do
  run "${phase}_np1_t2" "$phase" 1 2
  run "${phase}_np1_t1" "$phase" 1 1
  run "${phase}_np2_t1" "$phase" 2 1
done

python3 - "$out" <<'EOF'
import json, statistics, sys, re
out = sys.argv[1]
print("| phase | set-up | steps/s (median) | clips/s | exchange_s median / max | MB a rank sends a step |")
print("|---|---|---|---|---|---|")
for phase in ("detector", "clips"):
    for case, label in (("np1_t2", "1 process, 2 threads"), ("np1_t1", "1 process, 1 thread"), ("np2_t1", "2 processes, 1 thread each")):
        lines = [json.loads(l) for l in open("%s/%s_%s/metrics.jsonl" % (out, phase, case)) if l.strip()]
        if phase == "detector":
            lines = [l for l in lines if l["step"] <= 60]
        lines = lines[1:]  # the first window holds the start-up
        rate = statistics.median(l["steps_per_s"] for l in lines)
        exchange = [l["exchange_s"] for l in lines]
        sent = re.search(r"sends ([0-9.]+) MB", open("%s/%s_%s.log" % (out, phase, case)).read())
        print("| %s | %s | %.3f | %.3f | %.4f / %.4f s | %s |" % (phase, label, rate, 2 * rate, statistics.median(exchange), max(exchange),
                                                               sent.group(1) if sent else "0"))
EOF
