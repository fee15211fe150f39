#!/usr/bin/env python3
"""PnPNet against the KF baseline on its own detector, over seeds: issue 25's "Done when" as a table.

  python3 scripts/tracker_vs_kf.py --seed 0 RUN0/eval/metrics.json RUN0/eval_kf/metrics.json \
      --seed 1 RUN1/eval/metrics.json RUN1/eval_kf/metrics.json ... [--json OUT.json]

Each --seed gives a name, PnPNet's metrics.json (`pnp_eval` on the checkpoint) and the KF's
(`pnp_eval --tracker kf` on the same checkpoint). Prints a markdown table a seed a row (bold where
PnPNet is ahead), the means with half the range, and a verdict for each criterion: AMOTA, IDS, FP
and ADE / FDE at 60% recall ahead on every seed, the mean AMOTA lead beyond the spread of the leads
(half their range), the tracks' detection AP within 1 point of the detector's (the KF run's AP is
the detector's own), max recall at IoU 0.1 ahead. And where the AMOTA difference comes from: the
MOTAR difference summed over the recall levels of three bands, as AMOTA points.

The devkit reports FP and IDS at each tracker's own best-MOTA level, where a tracker that reaches
more recall also counts more FP; so the table also gives both at one recall: the level (of the 40)
at which the KF has its best MOTA, read from `nusc_tracking_details` (metrics_details.json's lists).
Each metrics file's build (Note [Records name their code], scripts/make_report.py) is printed.
Python's standard library only.
"""
import argparse
import json
import os


def pct(v):
    return None if v is None else 100 * v


def load(path):
    m = json.load(open(path))
    t, s = m["nusc_tracking"]["car"], m["system"]["car"]
    h = m.get("hota", {}).get("car", {})
    details = m.get("nusc_tracking_details", {}).get("car")
    return {"ap": pct(m["nusc_detection"]["car"]["AP"]), "amota": pct(t["amota"]), "amotp": t["amotp"], "ids": t["ids"], "fp": t["fp"],
            "fn": t["fn"], "recall": pct(t["recall"]), "hota": pct(h.get("hota")), "assa": pct(h.get("assa")), "ade": s.get("ADE@recall0.6"),
            "fde": s.get("FDE@recall0.6"), "max_recall": pct(s["max_recall@IoU0.1"]), "details": details, "build": m.get("build", {})}


def best_level(details):
    best = None
    for i, v in enumerate(details["mota"]):
        if v is not None and (best is None or v > details["mota"][best]):
            best = i
    return best


def at_level(details, i, key):
    return None if details is None or i is None else details[key][i]


def fmt(v, digits=1, suffix=""):
    return "-" if v is None else ("%.*f%s" % (digits, v, suffix))


def bold(p, k, digits=1, suffix="", lower_is_better=False):
    """PnPNet's figure, bold when ahead of the KF's."""
    text = fmt(p, digits, suffix)
    ahead = p is not None and k is not None and (p < k if lower_is_better else p > k)
    return "**%s**" % text if ahead else text


def cell(p, k, digits=1, suffix="", lower_is_better=False):
    """'p / k' with p bold when ahead."""
    return "%s / %s" % (bold(p, k, digits, suffix, lower_is_better), fmt(k, digits, suffix))


BANDS = (("recall >= 0.7", 0.7, 1.01), ("recall 0.4-0.7", 0.4, 0.7), ("recall < 0.4", 0.0, 0.4))


def motar_bands(p_details, k_details):
    """PnPNet's MOTAR minus the KF's, summed over the recall levels of each band as AMOTA points
    (AMOTA is the levels' mean MOTAR, unreached levels 0): where the AMOTA difference comes from."""
    if p_details is None or k_details is None:
        return None
    n = len(p_details["recall_hypo"])
    zero = lambda v: 0.0 if v is None else v
    out = {}
    for name, lo, hi in BANDS:
        out[name] = sum(100 * (zero(p_details["motar"][i]) - zero(k_details["motar"][i])) / n
                        for i in range(n) if lo <= p_details["recall_hypo"][i] < hi)
    return out


def spread(values):
    v = [x for x in values if x is not None]
    return (sum(v) / len(v), (max(v) - min(v)) / 2) if v else (None, None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", nargs=3, action="append", metavar=("NAME", "PNPNET_METRICS", "KF_METRICS"), required=True)
    ap.add_argument("--json", help="also write the figures and verdicts here")
    a = ap.parse_args()
    rows, out = [], {"seeds": []}
    print("| seed | AP: tracks / detector | AMOTA | IDS | FP | IDS / FP at the KF's best-MOTA recall | ADE / FDE @60% (m) | "
          "HOTA / AssA | max recall@0.1 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, pp, kp in a.seed:
        p, k = load(pp), load(kp)
        level = best_level(k["details"]) if k["details"] else None
        p_ids, p_fp = at_level(p["details"], level, "ids"), at_level(p["details"], level, "fp")
        k_ids, k_fp = at_level(k["details"], level, "ids"), at_level(k["details"], level, "fp")
        p["ids_at_kf_recall"], p["fp_at_kf_recall"], k["ids_at_kf_recall"], k["fp_at_kf_recall"] = p_ids, p_fp, k_ids, k_fp
        rows.append((name, p, k))
        ade = "%s / %s against %s / %s" % (bold(p["ade"], k["ade"], 2, lower_is_better=True), bold(p["fde"], k["fde"], 2, lower_is_better=True),
                                           fmt(k["ade"], 2), fmt(k["fde"], 2))
        level_text = "-" if level is None else "%s, %s (at recall %.3f)" % (
            cell(p_ids, k_ids, 0, lower_is_better=True), cell(p_fp, k_fp, 0, lower_is_better=True), k["details"]["recall_hypo"][level])
        print("| %s | %s / %s | %s | %s | %s | %s | %s | %s against %s | %s |" % (
            name, fmt(p["ap"]), fmt(k["ap"]), cell(p["amota"], k["amota"], 1, "%"), cell(p["ids"], k["ids"], 0, lower_is_better=True),
            cell(p["fp"], k["fp"], 0, lower_is_better=True), level_text, ade, fmt(p["hota"]) + " / " + fmt(p["assa"], 1, "%"),
            fmt(k["hota"]) + " / " + fmt(k["assa"], 1, "%"), cell(p["max_recall"], k["max_recall"])))
        out["seeds"].append({"name": name, "pnpnet": {x: v for x, v in p.items() if x != "details"},
                             "kf": {x: v for x, v in k.items() if x != "details"}, "kf_best_level": level,
                             "motar_bands": motar_bands(p["details"], k["details"])})
    print()
    for seed in out["seeds"]:
        if seed["motar_bands"]:
            print("- seed %s, PnPNet's MOTAR minus the KF's as AMOTA points: %s" % (
                seed["name"], ", ".join("%s %+.2f" % kv for kv in seed["motar_bands"].items())))
    means = {}
    for key in ("ap", "amota", "ids", "fp", "ids_at_kf_recall", "fp_at_kf_recall", "ade", "fde", "hota", "assa", "max_recall"):
        mp, sp = spread([r[1][key] for r in rows])
        mk, sk = spread([r[2][key] for r in rows])
        means[key] = {"pnpnet": [mp, sp], "kf": [mk, sk]}
        print("- %s: PnPNet %s ± %s, KF %s ± %s" % (key, fmt(mp, 2), fmt(sp, 2), fmt(mk, 2), fmt(sk, 2)))
    leads = [r[1]["amota"] - r[2]["amota"] for r in rows if r[1]["amota"] is not None and r[2]["amota"] is not None]
    mean_lead, lead_spread = spread(leads)

    def every(key, lower_is_better=False):
        ok = [(r[1][key] < r[2][key]) if lower_is_better else (r[1][key] > r[2][key]) for r in rows
              if r[1][key] is not None and r[2][key] is not None]
        if not ok:
            return "not measured (the metrics files lack what it needs)"
        return "holds on every seed" if len(ok) == len(rows) and all(ok) else "holds on %d of %d seeds" % (sum(ok), len(rows))

    verdicts = {
        "AMOTA ahead": every("amota"),
        "mean AMOTA lead beyond the spread of the leads": "%s (mean lead %+.2f points, leads %s, spread ±%.2f)" % (
            "holds" if mean_lead > lead_spread else "does not hold", mean_lead, ", ".join("%+.1f" % x for x in leads), lead_spread),
        "IDS ahead (best MOTA)": every("ids", True),
        "FP ahead (best MOTA)": every("fp", True),
        "IDS ahead at the KF's recall": every("ids_at_kf_recall", True),
        "FP ahead at the KF's recall": every("fp_at_kf_recall", True),
        "ADE ahead": every("ade", True),
        "FDE ahead": every("fde", True),
        "max recall@0.1 ahead": every("max_recall"),
        "tracks' AP within 1 point of the detector's": "holds on %d of %d seeds" % (
            sum(abs(r[1]["ap"] - r[2]["ap"]) <= 1.0 for r in rows), len(rows)),
    }
    print()
    for k, v in verdicts.items():
        print("- %s: %s" % (k, v))
    builds = sorted({"%s%s" % (r[i]["build"].get("commit", "unrecorded")[:12], " (dirty)" if r[i]["build"].get("dirty") else "")
                     for r in rows for i in (1, 2)})
    print("\nbuilds of the evaluations: %s" % ", ".join(builds))
    out.update({"means": means, "amota_leads": leads, "verdicts": verdicts, "builds": builds})
    if a.json:
        tmp = a.json + ".tmp"
        json.dump(out, open(tmp, "w"), indent=1)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
