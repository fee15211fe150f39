#!/usr/bin/env python3
"""Box by box: which false positives two tracking submissions share, and how high each ranks them.

    python3 scripts/false_positives_by_rank.py --dataroot D --version V --split S \
        --results A/results_nusc_track.json --against B/results_nusc_track.json [--class car]

Both submissions go through the devkit's loading (the reference's loaders, scripts/nusc_track_reference.py:
the class range, each box's score replaced by its track's mean, the gaps interpolated with the
devkit's own weights, as that script does without --fixed-interpolation). A box is
"true" when a box of the devkit's ground truth (with LiDAR or radar points, or interpolated between
two such) lies within 2 m of it (the devkit's distance; not its one-to-one matching, so a duplicate
counts true here), "hidden" when only an annotated object without points does (the devkit has no
box for it, so the box is a false positive of the kind tracking_breakdown calls
object_without_points), and "off" otherwise.
A box of A is "shared" when B has a box of the class within 1 m of it in the same frame.

For each recall (true boxes over ground-truth boxes) the script takes each submission's score
threshold that first reaches it and prints the false positives above it: hidden and off, how many
of them B also submits, how many sit in a track that is true in at least half its boxes, and how
many are the devkit's interpolations of a track's gap (boxes the file does not hold).
Issue 25's question: the detector is the same, so do the trackers submit other boxes, or rank the
same boxes differently?
"""
import argparse
import os
import sys
from collections import Counter, defaultdict

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import nusc_track_reference as ref  # noqa: E402

TRUE_M = ref.DIST_TH_TP
SHARED_M = 1.0
RECALLS = (0.4, 0.55, 0.7, 0.85)


def ground_truth(db, samples, split_scenes, cname):
    """(scene, timestamp) -> (xy of the devkit's ground truth [K, 2], xy of annotations without points [H, 2]).

    The devkit's ground truth is what it matches against: boxes with points within the class range,
    each track's gaps interpolated (an object hidden between two frames with points counts again)."""
    gt = ref.create_tracks(db, ref.filter_boxes(db, ref.load_gt(db, samples)), split_scenes, True, False)
    hidden = defaultdict(list)
    for s in samples:
        e = db.ego[s]
        key = (db.sample[s]["scene_token"], db.sample[s]["timestamp"])
        for a, cat in db.anns[s]:
            xy = a["translation"][:2]
            if (ref.CATEGORY_TO_TRACKING.get(cat) == cname and a["num_lidar_pts"] + a["num_radar_pts"] == 0
                    and np.hypot(xy[0] - e[0], xy[1] - e[1]) < ref.CLASS_RANGE[cname]):
                hidden[key].append(xy)
    return {(sc, t): (np.array([b.t[:2] for b in bl if b.name == cname]).reshape(-1, 2), np.array(hidden[(sc, t)]).reshape(-1, 2))
            for sc, frames in gt.items() for t, bl in frames.items()}


def loaded(db, path, samples, predefined, split_scenes, cname):
    """{scene: {timestamp: [Box]}} as the devkit evaluates them (mean scores, interpolated), and the
    ids of the boxes the file holds (the rest are the devkit's interpolations)."""
    pred = ref.filter_boxes(db, ref.load_results(path, samples, predefined))
    submitted = {id(b) for bl in pred.values() for b in bl}
    tracks = ref.create_tracks(db, pred, split_scenes, False, False)
    return {sc: {t: [b for b in bl if b.name == cname] for t, bl in frames.items()} for sc, frames in tracks.items()}, submitted


def nearest(xy, points):
    """The distance from xy to the nearest of points [N, 2] (inf when there are none)."""
    return np.min(np.hypot(points[:, 0] - xy[0], points[:, 1] - xy[1])) if len(points) else np.inf


def classify(tracks, submitted, other, gt):
    """[(score, kind, shared, track id, interpolated)] of every box, highest score first."""
    rows = []
    for sc, frames in tracks.items():
        for t, boxes in frames.items():
            seen, hidden = gt[(sc, t)]
            theirs = np.array([b.t[:2] for b in other[sc][t]]).reshape(-1, 2)
            for b in boxes:
                xy = b.t[:2]
                kind = "true" if nearest(xy, seen) < TRUE_M else ("hidden" if nearest(xy, hidden) < TRUE_M else "off")
                rows.append((b.score, kind, nearest(xy, theirs) < SHARED_M, (sc, b.tid), id(b) not in submitted))
    rows.sort(key=lambda r: -r[0])
    return rows


def report(name, rows, n_gt):
    boxes_of, true_of = Counter(r[3] for r in rows), Counter(r[3] for r in rows if r[1] == "true")
    print(f"{name}: {len(rows)} boxes, {sum(r[1] == 'true' for r in rows)} true, "
          f"{sum(r[1] == 'hidden' for r in rows)} hidden, {sum(r[1] == 'off' for r in rows)} off")
    true_seen, counts, k = 0, Counter(), 0
    for recall in RECALLS:
        while k < len(rows) and true_seen < recall * n_gt:
            score, kind, shared, track, interpolated = rows[k]
            k += 1
            if kind == "true":
                true_seen += 1
                continue
            counts[kind] += 1
            counts[kind + " shared"] += shared
            counts[kind + " interpolated"] += interpolated
            counts[kind + " in a true track"] += 2 * true_of[track] >= boxes_of[track]
        threshold = rows[k - 1][0] if k else float("nan")
        reached = "" if true_seen >= recall * n_gt else f", not reached: every box counted, {true_seen / n_gt:.3f} at most"
        print(f"  recall {recall:.2f} (score >= {threshold:.3f}{reached}): " +
              ", ".join(f"{kind} {counts[kind]} ({counts[kind + ' shared']} shared, {counts[kind + ' in a true track']} in a true "
                        f"track, {counts[kind + ' interpolated']} interpolated)" for kind in ("hidden", "off")))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for k in ("dataroot", "version", "split", "results", "against"):
        ap.add_argument("--" + k, required=True)
    ap.add_argument("--class", dest="cname", default="car")
    a = ap.parse_args()
    if a.cname not in ref.CLASS_RANGE:
        ref.fail("unknown tracking class %s" % a.cname)
    db = ref.Db(a.dataroot, a.version)
    split_scenes, predefined = ref.split_scene_names(db, a.dataroot, a.version, a.split)
    scene_set = {sc["token"] for sc in db.scenes if sc["name"] in split_scenes}
    samples = [s["token"] for s in db.samples if s["scene_token"] in scene_set]
    gt = ground_truth(db, samples, split_scenes, a.cname)
    n_gt = sum(len(seen) for seen, _ in gt.values())
    A, submitted_a = loaded(db, a.results, samples, predefined, split_scenes, a.cname)
    B, submitted_b = loaded(db, a.against, samples, predefined, split_scenes, a.cname)
    print(f"{a.cname}: {n_gt} ground-truth boxes; 'shared': the other submission has a box within {SHARED_M} m")
    report("results", classify(A, submitted_a, B, gt), n_gt)
    report("against", classify(B, submitted_b, A, gt), n_gt)


if __name__ == "__main__":
    main()
