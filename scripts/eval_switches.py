#!/usr/bin/env python3
"""Evaluation-time switches measured on one checkpoint: PnPNet and the KF baseline on its detector
(`pnp_eval --tracker kf`), each with the config as trained and with each variant's keys changed,
and one markdown table of what the tracking metrics and the error breakdown say
(Note [Tracking error causes], train/tracking_breakdown.h).

  python3 scripts/eval_switches.py --config runs/R/config.json --checkpoint runs/R/checkpoints/step_N.h5 \
      --out runs/R/switches [--variant 'name={"results": {"track_score": "detection"}}' ...] [--trackers pnpnet,kf]
      [--dataroot D --version V --split S]

Without --variant it runs the switches of issue 25 that need no training (the submitted score).
Each variant is a JSON object merged into the config (nested keys merge, others replace). Prints
the table and writes OUT/switches.md and OUT/switches.json (every run's metrics file path and
figures); each run's full metrics are in OUT/<variant>_<tracker>/metrics.json.
"""
import argparse
import json
import os
import subprocess
import sys

DEFAULT_VARIANTS = [
    ("as trained", {}),
    ("score: detection", {"results": {"track_score": "detection"}}),
    ("score: fused", {"results": {"track_score": "fused"}}),
]


def merge(base, change):
    out = dict(base)
    for k, v in change.items():
        out[k] = merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def row(name, tracker, m):
    t = m["nusc_tracking"]["car"]
    h = m["hota"]["car"] if "hota" in m["hota"]["car"] else {"hota": None, "deta": None, "assa": None}
    s = m["system"]["car"]
    b = m["tracking_breakdown"]["car"].get("best_mota", {"fp": {}, "ids": {}, "fn": {}})
    sep = m.get("score_separation", {}).get("car", {}).get("observed", {}).get("auc", {})
    fmt = lambda v, f: "-" if v is None else f % v
    pct = lambda v: "-" if v is None else "%.1f%%" % (100 * v)
    top = lambda kind: ", ".join("%s %d" % (k, v) for k, v in sorted(b[kind].items(), key=lambda kv: -kv[1])
                                 if k != "total" and v > 0)
    return {
        "variant": name, "tracker": tracker,
        "amota": t["amota"], "amotp": t["amotp"], "recall": t["recall"], "mota": t["mota"], "ids": t["ids"],
        "fp": t["fp"], "fn": t["fn"], "hota": h["hota"], "deta": h["deta"], "assa": h["assa"],
        "ade60": s.get("ADE@recall0.6"), "fde60": s.get("FDE@recall0.6"),
        "recall01": s["max_recall@IoU0.1"], "auc_tracker_track_mean": sep.get("tracker_track_mean"),
        "md": "| %s | %s | %s | %s m | %s | %s | %s | %s | %s | %s | %s / %s m | %s | %s | %s | %s |" % (
            name, tracker, pct(t["amota"]), fmt(t["amotp"], "%.2f"), pct(t["mota"]), fmt(t["ids"], "%d"), fmt(t["fp"], "%d"),
            fmt(t["fn"], "%d"), pct(h["hota"]), pct(h["assa"]), fmt(s.get("ADE@recall0.6"), "%.2f"),
            fmt(s.get("FDE@recall0.6"), "%.2f"), pct(s["max_recall@IoU0.1"]), top("fp"), top("ids"), top("fn")),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--variant", action="append", default=[], help="NAME=JSON merged into the config")
    ap.add_argument("--trackers", default="pnpnet,kf")
    ap.add_argument("--pnp-eval", default="build/bin/pnp_eval")
    for k in ("dataroot", "version", "split"):
        ap.add_argument("--" + k, default="")
    a = ap.parse_args()
    variants = DEFAULT_VARIANTS
    if a.variant:
        variants = [("as trained", {})]
        for v in a.variant:
            name, _, text = v.partition("=")
            if name in (n for n, _ in variants):
                sys.exit("eval_switches: --variant %s: that name is taken (the 'as trained' row always runs first); name it otherwise" % name)
            try:
                variants.append((name, json.loads(text)))
            except json.JSONDecodeError as e:
                sys.exit("eval_switches: --variant %s: not JSON (%s)" % (name, e))
    base = json.load(open(a.config))
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for name, change in variants:
        slug = "".join(c if c.isalnum() else "_" for c in name)
        config_path = os.path.join(a.out, slug + ".json")
        with open(config_path + ".tmp", "w") as f:
            json.dump(merge(base, change), f, indent=2)
        os.replace(config_path + ".tmp", config_path)
        for tracker in a.trackers.split(","):
            out_dir = os.path.join(a.out, slug + "_" + tracker)
            cmd = [a.pnp_eval, "--config", config_path, "--checkpoint", a.checkpoint, "--out", out_dir]
            if tracker == "kf":
                cmd += ["--tracker", "kf"]
            for k in ("dataroot", "version", "split"):
                if getattr(a, k):
                    cmd += ["--" + k, getattr(a, k)]
            print("eval_switches: %s, %s" % (name, tracker), flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            r = row(name, tracker, json.load(open(os.path.join(out_dir, "metrics.json"))))
            r["metrics"] = os.path.join(out_dir, "metrics.json")
            rows.append(r)
    header = ("| variant | tracker | AMOTA | AMOTP | MOTA | IDS | FP | FN | HOTA | AssA | ADE / FDE @60% | max recall@0.1 "
              "| FP by cause | IDS by cause | FN by cause |\n|" + "---|" * 15)
    table = header + "\n" + "\n".join(r["md"] for r in rows) + "\n"
    print(table)
    with open(os.path.join(a.out, "switches.md"), "w") as f:
        f.write(table)
    with open(os.path.join(a.out, "switches.json"), "w") as f:
        json.dump([{k: v for k, v in r.items() if k != "md"} for r in rows], f, indent=1)


if __name__ == "__main__":
    main()
