#!/usr/bin/env python3
"""Writes a nuScenes detection results file for every sample of a dataset split, for timing and
checking evaluators: each car annotation jittered (about 0.3 m), plus random false positives, up to
--boxes boxes a sample, scores without ties. Standard library only.

  scripts/make_fake_results.py --dataroot D --version V --split synth_val --out results.json
"""
import argparse, json, math, os, random

def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataroot", required=True)
    ap.add_argument("--version", required=True)
    ap.add_argument("--split", required=True, help="a split of VERSION/splits.json")
    ap.add_argument("--out", required=True)
    ap.add_argument("--boxes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rnd = random.Random(a.seed)
    folder = os.path.join(a.dataroot, a.version)
    load = lambda t: json.load(open(os.path.join(folder, t + ".json")))
    scenes = set(json.load(open(os.path.join(folder, "splits.json")))[a.split])
    scene_tokens = {s["token"] for s in load("scene") if s["name"] in scenes}
    samples = [s["token"] for s in load("sample") if s["scene_token"] in scene_tokens]
    wanted = set(samples)
    cars = {c["token"] for c in load("category") if c["name"] == "vehicle.car"}
    car_instances = {i["token"] for i in load("instance") if i["category_token"] in cars}
    by_sample = {s: [] for s in samples}
    for ann in load("sample_annotation"):
        if ann["sample_token"] in wanted and ann["instance_token"] in car_instances:
            by_sample[ann["sample_token"]].append(ann)
    results, score = {}, 1.0
    for s in samples:
        boxes = []
        for ann in by_sample[s][: a.boxes]:
            t = ann["translation"]
            boxes.append(([t[0] + rnd.gauss(0, 0.3), t[1] + rnd.gauss(0, 0.3), t[2]], ann["size"], ann["rotation"]))
        anchor = by_sample[s][0]["translation"] if by_sample[s] else [0.0, 0.0, 0.0]
        while len(boxes) < a.boxes:
            ang = rnd.uniform(-math.pi, math.pi)
            boxes.append(([anchor[0] + rnd.uniform(-40, 40), anchor[1] + rnd.uniform(-40, 40), 0.8], [1.9, 4.6, 1.6],
                          [math.cos(ang / 2), 0.0, 0.0, math.sin(ang / 2)]))
        out = []
        for tr, size, rot in boxes:
            score -= 1e-7
            out.append({"sample_token": s, "translation": tr, "size": size, "rotation": rot, "velocity": [0.0, 0.0],
                        "detection_name": "car", "detection_score": score * rnd.uniform(0.5, 1.0), "attribute_name": "vehicle.parked"})
        results[s] = out
    meta = {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False, "use_external": False}
    json.dump({"meta": meta, "results": results}, open(a.out, "w"))
    print(f"{a.out}: {len(samples)} samples, {sum(len(v) for v in results.values())} boxes")

if __name__ == "__main__":
    main()
