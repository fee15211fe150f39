#!/usr/bin/env python3
"""Writes a nuScenes tracking submission built from a split's ground truth with controlled defects,
for cross-checking tracking evaluators (pnp_eval against scripts/nusc_track_reference.py and the
devkit). Deterministic from --seed. Standard library only.

  /usr/bin/python3 scripts/make_tracking_results.py --dataroot D --version V --split S --out R.json --seed N
        [--mode gt|gtvis|mixed|lowrecall|tiny|nasty]

Every sample of the split is present (empty lists allowed); each box has sample_token, translation,
size, rotation, velocity, tracking_id (a string), tracking_name, tracking_score. Boxes are written
for every GT object with a tracking name, whatever its range or point count (the evaluator filters).
Modes:
  gt         the ground truth itself: score 1.0, tracking_id = instance token (not a perfect score: the
             evaluator drops GT boxes without points and fills them back only inside a track, while
             predictions are not point-filtered).
  gtvis      the same, only the GT boxes with lidar + radar points (AMOTA 1 up to the devkit's quirks).
  mixed      (default) position noise (0.2 m a coordinate); 10% of GT tracks dropped, and 80% of the GT
             boxes without points (those the evaluator drops: predicted, they are false alarms); gaps (1-3 interior
             keyframes of a track missing, so the evaluator interpolates); fragments (a track cut in two
             ids with 1-3 missing keyframes between); stretches of 1-3 boxes moved 2.02-2.3 m off (just
             beyond the 2 m gate: a miss and a false alarm under the same id); identity switches (two
             tracks of one class swap ids from a common keyframe on); false tracks (2-10 keyframes, some
             with a gap); 30% of the tracks score with one of three shared values (tied scores), the
             others a track score plus per-box jitter.
  lowrecall  mixed with 60% of the GT tracks dropped: the highest recall levels are never reached.
  tiny       mixed with 95% dropped: recall stays under 0.1, no recall level is reached.
  nasty      mixed plus per-box class flips inside a track, all scores in two tied values, and track
             ids reused across classes in a scene.
"""
import argparse, json, math, os, random

TRACKING = {"vehicle.bicycle": "bicycle", "vehicle.bus.bendy": "bus", "vehicle.bus.rigid": "bus", "vehicle.car": "car",
            "vehicle.motorcycle": "motorcycle", "human.pedestrian.adult": "pedestrian",
            "human.pedestrian.child": "pedestrian", "human.pedestrian.construction_worker": "pedestrian",
            "human.pedestrian.police_officer": "pedestrian", "vehicle.trailer": "trailer", "vehicle.truck": "truck"}
SIZES = {"car": [1.9, 4.6, 1.7], "pedestrian": [0.7, 0.7, 1.8], "truck": [2.5, 7.0, 3.0], "bus": [2.9, 11.0, 3.5],
         "trailer": [2.5, 10.0, 3.8], "bicycle": [0.6, 1.7, 1.3], "motorcycle": [0.8, 2.1, 1.5]}
OFFICIAL_SPLITS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "configs", "splits", "nuscenes.json")
# drop: GT tracks not predicted; unseen: share of the GT boxes without points that are predicted; gap, frag, far,
# switch: shares of the tracks with that defect; false: false tracks per GT track; tied: share of the ids with
# a tied score; flip: per-box class flips; ties: the tied score values.
_BASE = dict(unseen=0.2, drop=0.10, gap=0.30, frag=0.15, far=0.10, switch=0.10, false=0.15, tied=0.30, flip=0.0,
             ties=(0.25, 0.5, 0.75))
MODES = {"mixed": dict(_BASE), "lowrecall": dict(_BASE, drop=0.60), "tiny": dict(_BASE, drop=0.95),
         "nasty": dict(_BASE, switch=0.15, false=0.20, tied=1.0, flip=0.03, ties=(0.4, 0.6))}


def yaw_quat(yaw):
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for k in ("dataroot", "version", "split", "out"):
        ap.add_argument("--" + k, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--mode", default="mixed", choices=["gt", "gtvis"] + sorted(MODES))
    a = ap.parse_args()
    rnd = random.Random(a.seed)
    folder = os.path.join(a.dataroot, a.version)
    load = lambda t: json.load(open(os.path.join(folder, t + ".json")))
    custom = os.path.join(folder, "splits.json")
    splits = json.load(open(custom)) if os.path.isfile(custom) else {}
    if a.split not in splits:
        splits = json.load(open(OFFICIAL_SPLITS))
    names = set(splits[a.split])
    scenes = [s for s in load("scene") if s["name"] in names]
    sample = {s["token"]: s for s in load("sample")}
    cats = {c["token"]: c["name"] for c in load("category")}
    inst_name = {i["token"]: TRACKING.get(cats[i["category_token"]]) for i in load("instance")}
    anns = {}
    for ann in load("sample_annotation"):
        if ann["sample_token"] in sample and inst_name[ann["instance_token"]] is not None:
            anns.setdefault(ann["sample_token"], []).append(ann)
    channel = {s["token"]: s["channel"] for s in load("sensor")}
    cs_channel = {c["token"]: channel[c["sensor_token"]] for c in load("calibrated_sensor")}
    poses = {e["token"]: e["translation"] for e in load("ego_pose")}
    ego = {sd["sample_token"]: poses[sd["ego_pose_token"]] for sd in load("sample_data")
           if sd["is_key_frame"] and cs_channel[sd["calibrated_sensor_token"]] == "LIDAR_TOP"}

    results = {}
    for si, sc in enumerate(scenes):
        order, tok = [], sc["first_sample_token"]
        while True:
            order.append(tok)
            if tok == sc["last_sample_token"]:
                break
            tok = sample[tok]["next"]
        times = [sample[s]["timestamp"] * 1e-6 for s in order]
        for s in order:
            results[s] = []
        # GT tracks: instance -> {frame index: annotation}, in first-appearance order
        tracks = {}
        for k, s in enumerate(order):
            for ann in anns.get(s, []):
                tracks.setdefault(ann["instance_token"], {})[k] = ann

        def velocity(tr, k):
            ks = sorted(tr)
            i = ks.index(k)
            k0, k1 = ks[max(i - 1, 0)], ks[min(i + 1, len(ks) - 1)]
            if k0 == k1:
                return [0.0, 0.0]
            p0, p1, dt = tr[k0]["translation"], tr[k1]["translation"], times[k1] - times[k0]
            return [(p1[0] - p0[0]) / dt, (p1[1] - p0[1]) / dt]

        if a.mode in ("gt", "gtvis"):
            for inst, tr in tracks.items():
                for k, ann in tr.items():
                    if a.mode == "gtvis" and ann["num_lidar_pts"] + ann["num_radar_pts"] == 0:
                        continue
                    results[order[k]].append({"sample_token": order[k], "translation": ann["translation"],
                                              "size": ann["size"], "rotation": ann["rotation"],
                                              "velocity": velocity(tr, k), "tracking_id": inst,
                                              "tracking_name": inst_name[inst], "tracking_score": 1.0})
            continue

        p = MODES[a.mode]
        ids = iter(range(10 ** 9))
        new_id = lambda: "s%d-t%d" % (si, next(ids))
        # predicted boxes: (frame, id, name, translation, size, rotation, velocity), grouped per predicted id
        pred = []
        by_class = {}
        for inst, tr in tracks.items():
            if rnd.random() < p["drop"]:
                continue
            ks = sorted(tr)
            name = inst_name[inst]
            keep = set(ks)
            tid = new_id()
            ids_at = {k: tid for k in ks}
            if len(ks) >= 3 and rnd.random() < p["gap"]:  # interior keyframes missing, same id
                start = rnd.randint(1, len(ks) - 2)
                for k in ks[start:start + rnd.randint(1, 3)]:
                    if k != ks[-1]:
                        keep.discard(k)
            if len(ks) >= 6 and rnd.random() < p["frag"]:  # cut in two ids with a hole between
                cut = rnd.randint(2, len(ks) - 3)
                hole = ks[cut:cut + rnd.randint(1, 3)]
                keep.difference_update(hole)
                tid2 = new_id()
                for k in ks[cut:]:
                    ids_at[k] = tid2
            far = set()
            if len(ks) >= 4 and rnd.random() < p["far"]:  # just beyond the 2 m gate for a stretch
                start = rnd.randint(1, len(ks) - 2)
                far = set(ks[start:start + rnd.randint(1, 3)])
            for k in ks:
                if k not in keep:
                    continue
                ann = tr[k]
                if ann["num_lidar_pts"] + ann["num_radar_pts"] == 0 and rnd.random() >= p["unseen"]:
                    continue
                x, y, z = ann["translation"]
                if k in far:
                    ang, r = rnd.uniform(-math.pi, math.pi), 2.0 + rnd.uniform(0.02, 0.3)
                    x, y = x + r * math.cos(ang), y + r * math.sin(ang)
                else:
                    x, y = x + rnd.gauss(0, 0.2), y + rnd.gauss(0, 0.2)
                box = [k, ids_at[k], name, [x, y, z], ann["size"], ann["rotation"], velocity(tr, k)]
                pred.append(box)
                by_class.setdefault(name, {}).setdefault(inst, []).append(box)
        # identity switches: two tracks of a class that share keyframes swap ids from one of them on
        for name, insts in by_class.items():
            keys = list(insts)
            for _ in range(int(round(p["switch"] * len(keys)))):
                if len(keys) < 2:
                    break
                i1, i2 = rnd.sample(keys, 2)
                common = sorted({b[0] for b in insts[i1]} & {b[0] for b in insts[i2]})
                if len(common) < 2:
                    continue
                k0 = rnd.choice(common[1:])
                for b1 in insts[i1]:
                    for b2 in insts[i2]:
                        if b1[0] == b2[0] and b1[0] >= k0:
                            b1[1], b2[1] = b2[1], b1[1]
        # false tracks near the ego
        names_here = sorted({inst_name[i] for i in tracks}) or ["car"]
        for _ in range(int(round(p["false"] * max(len(tracks), 4)))):
            name = rnd.choice(names_here)
            k0 = rnd.randrange(len(order))
            length = rnd.randint(2, 10)
            e = ego[order[k0]]
            ang, r = rnd.uniform(-math.pi, math.pi), rnd.uniform(3, 45)
            x, y = e[0] + r * math.cos(ang), e[1] + r * math.sin(ang)
            yaw, speed = rnd.uniform(-math.pi, math.pi), rnd.uniform(0, 8 if name != "pedestrian" else 1.5)
            tid = new_id()
            skip = rnd.randint(k0 + 1, k0 + length - 2) if length >= 3 and rnd.random() < 0.3 else -1
            for k in range(k0, min(k0 + length, len(order))):
                dt = times[k] - times[k0]
                if k != skip:
                    pred.append([k, tid, name, [x + speed * dt * math.cos(yaw), y + speed * dt * math.sin(yaw), 1.0],
                                 SIZES[name], yaw_quat(yaw), [speed * math.cos(yaw), speed * math.sin(yaw)]])
        if a.mode == "nasty":  # reuse ids across classes: the first id of each class becomes one shared string
            firsts = {}
            for b in pred:
                firsts.setdefault(b[2], b[1])
            shared = "s%d-shared" % si
            for b in pred:
                if b[1] == firsts.get(b[2]):
                    b[1] = shared
        # scores: tied values for a share of the ids, a track score plus jitter for the rest
        track_score = {}
        for b in pred:
            if b[1] not in track_score:
                tied = rnd.random() < p["tied"]
                track_score[b[1]] = ("tied", rnd.choice(p["ties"])) if tied else ("free", rnd.uniform(0.05, 1.0))
        all_names = sorted(SIZES)
        for b in pred:
            kind, v = track_score[b[1]]
            score = v if kind == "tied" else min(1.0, max(0.001, v + rnd.gauss(0, 0.05)))
            name = b[2]
            if p["flip"] and rnd.random() < p["flip"]:
                name = rnd.choice(all_names)
            results[order[b[0]]].append({"sample_token": order[b[0]], "translation": b[3], "size": b[4],
                                         "rotation": b[5], "velocity": b[6], "tracking_id": b[1],
                                         "tracking_name": name, "tracking_score": score})
    for s, boxes in results.items():
        rnd.shuffle(boxes)
        if len(boxes) > 500:
            e = ego[s]
            boxes.sort(key=lambda b: math.hypot(b["translation"][0] - e[0], b["translation"][1] - e[1]))
            del boxes[500:]
    meta = {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False, "use_external": False}
    with open(a.out, "w") as f:
        json.dump({"meta": meta, "results": results}, f)
    n = sum(len(v) for v in results.values())
    print("make_tracking_results: %d boxes over %d samples -> %s" % (n, len(results), a.out))


if __name__ == "__main__":
    main()
