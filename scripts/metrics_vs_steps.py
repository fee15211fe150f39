#!/usr/bin/env python3
"""AMOTA and IDS of PnPNet and of the KF on its detector against tracker-phase steps, over seeds
(issue 25, Deliver 5): every checkpoint of each run from its detector phase's end on is evaluated
on the config's validation split (`pnp_eval`, and `pnp_eval --tracker kf`; an evaluation of the
checkpoint already in DIR or in the run's eval / eval_kf folder is kept), then one PNG per metric with a line per run and tracker.

  python3 scripts/metrics_vs_steps.py --run 0 RUN0 --run 1 RUN1 ... --out DIR [--pnp-eval build/bin/pnp_eval]
      [--plot build/bin/pnp_plot] [--every N] [--from-step S]

Writes DIR/metrics_vs_steps.json (every point, with the evaluations' builds), DIR/amota_vs_steps.png
and DIR/ids_vs_steps.png. Python's standard library only.
"""
import argparse
import glob
import json
import os
import re
import subprocess

COLOURS = [(40, 110, 220), (220, 90, 40), (20, 150, 60), (150, 60, 170), (120, 120, 120)]


def evaluate(pnp_eval, run, checkpoint, out, tracker, dataroot):
    """The checkpoint's metrics: an evaluation of it already in OUT or in the run's own eval (PnPNet) or
    eval_kf (KF) folder on the config's dataset is kept; otherwise pnp_eval runs."""
    metrics = os.path.join(out, "metrics.json")
    for path in (metrics, os.path.join(run, "eval" if tracker == "pnpnet" else "eval_kf", "metrics.json")):
        if os.path.exists(path):
            m = json.load(open(path))
            if os.path.normpath(m.get("checkpoint", {}).get("path", "")) == os.path.normpath(checkpoint) and \
                    m.get("method", {}).get("tracker") == tracker and m.get("dataset", {}).get("dataroot") == dataroot:
                return m
    command = [pnp_eval, "--config", os.path.join(run, "config.json"), "--checkpoint", checkpoint, "--out", out]
    if tracker == "kf":
        command += ["--tracker", "kf"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return json.load(open(metrics))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", nargs=2, action="append", metavar=("NAME", "RUN_DIR"), required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--pnp-eval", default="build/bin/pnp_eval")
    ap.add_argument("--plot", default="build/bin/pnp_plot")
    ap.add_argument("--every", type=int, default=1, help="evaluate every Nth checkpoint of the tracker phase (the last always)")
    ap.add_argument("--from-step", type=int, default=0, help="tracker-phase steps before this are left out")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    points, split = [], ""
    for name, run in a.run:
        config = json.load(open(os.path.join(run, "config.json")))
        split = config["data"]["val_split"]
        first = 0 if config["train"]["init_from"] else config["train"]["detector_steps"]  # config.json holds every key
        checkpoints = sorted(glob.glob(os.path.join(run, "checkpoints", "step_*.h5")))
        steps = [(int(re.search(r"step_(\d+)", c).group(1)), c) for c in checkpoints]
        phase = [(s, c) for s, c in steps if s >= first + a.from_step]
        chosen = [x for i, x in enumerate(phase) if i % a.every == 0 or i + 1 == len(phase)]
        for step, checkpoint in chosen:
            for tracker in ("pnpnet", "kf"):
                out = os.path.join(a.out, "%s_step%d_%s" % (name, step, tracker))
                m = evaluate(a.pnp_eval, run, checkpoint, out, tracker, config["data"]["dataroot"])
                t = m["nusc_tracking"]["car"]
                points.append({"run": name, "tracker": tracker, "tracker_step": step - first, "amota": t["amota"], "ids": t["ids"],
                               "fp": t["fp"], "build": m.get("build")})
                print("%s step %d %s: AMOTA %.1f%%, IDS %d, FP %d" % (name, step - first, tracker, 100 * t["amota"], t["ids"], t["fp"]))
    tmp = os.path.join(a.out, "metrics_vs_steps.json.tmp")
    json.dump(points, open(tmp, "w"), indent=1)
    os.replace(tmp, os.path.join(a.out, "metrics_vs_steps.json"))
    for key, label, scale in (("amota", "AMOTA (%)", 100), ("ids", "IDS", 1)):
        series = []
        for i, (name, _) in enumerate(a.run):
            for tracker in ("pnpnet", "kf"):
                pts = [[p["tracker_step"], scale * p[key]] for p in points if p["run"] == name and p["tracker"] == tracker]
                series.append({"name": "%s, seed %s" % ("PnPNet" if tracker == "pnpnet" else "its KF", name),
                               "colour": list(COLOURS[i % len(COLOURS)] if tracker == "pnpnet" else
                                              tuple(min(255, c + 110) for c in COLOURS[i % len(COLOURS)])),
                               "points": pts})
        spec = {"title": "%s against tracker-phase steps (%s)" % (label, split), "x_label": "tracker-phase step", "log_y": False,
                "series": series}
        spec_path = os.path.join(a.out, "%s_vs_steps.json" % key)
        json.dump(spec, open(spec_path, "w"))
        subprocess.run([a.plot, "--spec", spec_path, "--out", os.path.join(a.out, "%s_vs_steps.png" % key)], check=True)


if __name__ == "__main__":
    main()
