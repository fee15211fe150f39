#!/usr/bin/env python3
"""An independent re-implementation of the nuScenes devkit's detection AP (devkit 1.2:
nuscenes/eval/detection/algo.py accumulate + calc_ap, and the filters of
eval/common/loaders.py), written from its published rules in numpy, to cross-check pnp_eval on
the same results file. Prints {"AP@0.5": ..., ..., "AP": ...} for one class.

  /usr/bin/python3 scripts/nusc_ap_reference.py --dataroot D --version V --split S --results R.json
"""
import argparse, json, math, os
import numpy as np

def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for k in ("dataroot", "version", "split", "results"):
        ap.add_argument("--" + k, required=True)
    ap.add_argument("--class-name", default="car")
    ap.add_argument("--range", type=float, default=50.0)
    a = ap.parse_args()
    folder = os.path.join(a.dataroot, a.version)
    load = lambda t: json.load(open(os.path.join(folder, t + ".json")))
    split_scenes = set(json.load(open(os.path.join(folder, "splits.json")))[a.split])
    scenes = {s["token"] for s in load("scene") if s["name"] in split_scenes}
    samples = {s["token"] for s in load("sample") if s["scene_token"] in scenes}
    sensors = {s["token"] for s in load("sensor") if s["channel"] == "LIDAR_TOP"}
    calib = {c["token"] for c in load("calibrated_sensor") if c["sensor_token"] in sensors}
    ego = {e["token"]: e["translation"] for e in load("ego_pose")}
    sample_ego = {}
    for sd in load("sample_data"):
        if sd["is_key_frame"] and sd["calibrated_sensor_token"] in calib and sd["sample_token"] in samples:
            sample_ego[sd["sample_token"]] = ego[sd["ego_pose_token"]]
    cats = {c["token"]: c["name"] for c in load("category")}
    inst_cat = {i["token"]: cats[i["category_token"]] for i in load("instance")}
    name_of = {"vehicle.car": "car"}
    dist = lambda s, t: math.hypot(t[0] - sample_ego[s][0], t[1] - sample_ego[s][1])
    gt = {s: [] for s in samples}   # the devkit keeps each sample's annotations in table order
    for ann in load("sample_annotation"):
        s = ann["sample_token"]
        if s in samples and name_of.get(inst_cat[ann["instance_token"]]) == a.class_name:
            if dist(s, ann["translation"]) < a.range and ann["num_lidar_pts"] + ann["num_radar_pts"] > 0:
                gt[s].append(ann["translation"])
    res = json.load(open(a.results))["results"]
    preds = []  # (score, sample, translation) in file order
    for s, boxes in res.items():
        for b in boxes:
            if b["detection_name"] == a.class_name and dist(s, b["translation"]) < a.range:
                preds.append((b["detection_score"], s, b["translation"]))
    npos = sum(len(v) for v in gt.values())
    out = {}
    confs = [p[0] for p in preds]
    sortind = [i for (v, i) in sorted((v, i) for (i, v) in enumerate(confs))][::-1]
    for th in (0.5, 1.0, 2.0, 4.0):
        taken, tp, fp = set(), [], []
        for ind in sortind:
            _, s, t = preds[ind]
            min_dist, match = np.inf, None
            for gi, g in enumerate(gt[s]):
                if (s, gi) not in taken:
                    d = math.hypot(g[0] - t[0], g[1] - t[1])
                    if d < min_dist:
                        min_dist, match = d, gi
            if min_dist < th:
                taken.add((s, match)); tp.append(1); fp.append(0)
            else:
                tp.append(0); fp.append(1)
        if sum(tp) == 0:
            out["AP@%.1f" % th] = 0.0
            continue
        tp, fp = np.cumsum(tp).astype(float), np.cumsum(fp).astype(float)
        prec, rec = tp / (fp + tp), tp / float(npos)
        prec = np.interp(np.linspace(0, 1, 101), rec, prec, right=0)
        p = prec[round(100 * 0.1) + 1:] - 0.1
        p[p < 0] = 0
        out["AP@%.1f" % th] = float(np.mean(p)) / (1.0 - 0.1)
    out["AP"] = sum(out.values()) / 4
    print(json.dumps(out))

if __name__ == "__main__":
    main()
