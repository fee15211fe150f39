#!/usr/bin/python3
"""Hand-made HOTA cases with known answers for the C++ HOTA's tests (train/hota.h).

Writes tests/data/reference_hota.json: a JSON list of cases, each
  {"name", "frames": [{"gt": [[id, x, y], ...], "pred": [[id, x, y], ...]}, ...]   (one sequence)
   or "sequences": [[frames...], [frames...]]                                    (several, combined),
   "expected": {"hota", "deta", "assa", "loca", "detre", "detpr", "assre", "asspr", "hota0", "loca0"},
   optional "derivation": the value worked out by hand}.
The expected values come from the numpy HOTA of scripts/nusc_track_reference.py (TrackEval's HOTA
re-implemented from its rules: similarity max(0, 1 - d / 2 m) on the x-y distance, alphas
np.arange(0.05, 0.99, 0.05), sequences combined as TrackEval does, means over the 19 alphas); where a
case has a derivation, the script also checks the hand value. Coordinates are dyadic, so the
distances and similarities are exact. The values were cross-checked by hand (once, outside the repo)
against TrackEval's own trackeval/metrics/hota.py (github:JonathonLuiten/TrackEval): every expected
value equal bit for bit. This script never needs TrackEval to run. Deterministic;
the file is committed and the C++ tests never run Python.

    /usr/bin/python3 scripts/make_hota_reference.py
"""
import importlib.util
import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("nusc_track_reference", os.path.join(HERE, "nusc_track_reference.py"))
ntr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ntr)

EXPECTED_KEYS = ["hota", "deta", "assa", "loca", "detre", "detpr", "assre", "asspr", "hota0", "loca0"]
N = 19  # alphas 0.05 ... 0.95


def a_at(t):
    return [10.0 + t, 5.0]


def b_at(t):
    return [10.0 + t, 15.0]


def shift(xy, dx, dy=0.0):
    return [xy[0] + dx, xy[1] + dy]


def frame(gt, pred):
    return {"gt": [[i] + list(xy) for i, xy in gt], "pred": [[i] + list(xy) for i, xy in pred]}


def mean_over(values_le, n_le, values_gt):
    """Mean over the 19 alphas of a value that is values_le at the first n_le alphas, values_gt after."""
    return (n_le * values_le + (N - n_le) * values_gt) / N


def cases():
    T = range(4)
    out = []

    # 1. perfect tracking
    out.append({"name": "perfect", "frames": [frame([(1, a_at(t)), (2, b_at(t))], [(11, a_at(t)), (12, b_at(t))])
                                             for t in T],
                "derivation": "8 TP at every alpha, one pred id per gt id: DetA = AssA = LocA = HOTA = 1",
                "hand": dict(hota=1, deta=1, assa=1, loca=1, detre=1, detpr=1, assre=1, asspr=1, hota0=1, loca0=1)})

    # 2. one id switch halfway
    out.append({"name": "id_switch_halfway",
                "frames": [frame([(1, a_at(t))], [(11 if t < 2 else 12, a_at(t))]) for t in T],
                "derivation": "TP 4, DetA 1; matches (1,11) = (1,12) = 2, |gt| = 4, |pred| = 2 each: "
                              "AssA = (2*2/(4+2-2) + 2*2/(4+2-2))/4 = 1/2, AssRe = (2*2/4 + 2*2/4)/4 = 1/2, "
                              "AssPr = (2*2/2 + 2*2/2)/4 = 1; HOTA = sqrt(1/2)",
                "hand": dict(hota=np.sqrt(0.5), deta=1, assa=0.5, loca=1, detre=1, detpr=1, assre=0.5, asspr=1,
                             hota0=np.sqrt(0.5), loca0=1)})

    # 3. all boxes 1 m off: sim exactly 0.5
    v = 10 / N
    out.append({"name": "offset_1m", "frames": [frame([(1, a_at(t))], [(11, shift(a_at(t), 1.0))]) for t in T],
                "derivation": "d = 1, sim = 0.5 exactly; alpha[9] is exactly 0.5, so TP at the 10 alphas "
                              "0.05..0.5 (HOTA = DetA = AssA = 1, LocA 0.5) and none at the 9 alphas 0.55..0.95 "
                              "(FN = FP = 4, HOTA 0, LocA = max(1e-10, 0) / max(1e-10, 0) = 1): HOTA = 10/19, "
                              "LocA = (10*0.5 + 9*1)/19 = 14/19, HOTA(0) = 1, LocA(0) = 0.5",
                "hand": dict(hota=v, deta=v, assa=v, loca=14 / N, detre=v, detpr=v, assre=v, asspr=v, hota0=1,
                             loca0=0.5)})

    # 4. all boxes 0.8 m off: sim = 1 - 0.4 = 0.6 (the double nearest 0.6), where eps matters
    v = 12 / N
    out.append({"name": "offset_0p8m_eps", "frames": [frame([(1, [0.0, 0.0])], [(11, [0.0, 0.8])]) for _ in T],
                "derivation": "sim = 1 - 0.8/2 = 0.6 (double 0.59999999999999998), alpha[11] = "
                              "0.6000000000000001 > sim, but sim >= alpha - eps: TP at the 12 alphas 0.05..0.6, "
                              "none at 0.65..0.95; HOTA = 12/19, LocA = (12*0.6 + 7)/19, LocA(0) = 0.6 "
                              "(without the eps: 11/19)",
                "hand": dict(hota=v, deta=v, assa=v, loca=(12 * (1 - 0.8 / 2) + 7) / N, detre=v, detpr=v, assre=v,
                             asspr=v, hota0=1, loca0=1 - 0.8 / 2)})

    # 5. a false-positive track beside a perfect one
    out.append({"name": "false_positive_track",
                "frames": [frame([(1, a_at(t))], [(11, a_at(t)), (12, shift(a_at(t), 0.0, -10.0))]) for t in T],
                "derivation": "TP 4, FP 4, FN 0: DetA = 4/8, DetRe 1, DetPr 1/2; AssA 1; HOTA = sqrt(1/2)",
                "hand": dict(hota=np.sqrt(0.5), deta=0.5, assa=1, loca=1, detre=1, detpr=0.5, assre=1, asspr=1,
                             hota0=np.sqrt(0.5), loca0=1)})

    # 6. a missed object
    out.append({"name": "missed_object",
                "frames": [frame([(1, a_at(t)), (2, b_at(t))], [(11, a_at(t))]) for t in T],
                "derivation": "TP 4, FN 4, FP 0: DetA = 4/8, DetRe 1/2, DetPr 1; AssA 1; HOTA = sqrt(1/2)",
                "hand": dict(hota=np.sqrt(0.5), deta=0.5, assa=1, loca=1, detre=0.5, detpr=1, assre=1, asspr=1,
                             hota0=np.sqrt(0.5), loca0=1)})

    # 7. two objects whose pred ids swap halfway
    out.append({"name": "two_objects_swapped",
                "frames": [frame([(1, a_at(t)), (2, b_at(t))],
                                 [(11, a_at(t)), (12, b_at(t))] if t < 2 else [(11, b_at(t)), (12, a_at(t))])
                           for t in T],
                "derivation": "TP 8; four (gt, pred) pairs with 2 matches each, |gt| = |pred| = 4: "
                              "AssA = 4 * 2*2/(4+4-2) / 8 = 1/3, AssRe = AssPr = 4 * 2*2/4 / 8 = 1/2; "
                              "HOTA = sqrt(1/3)",
                "hand": dict(hota=np.sqrt(1 / 3), deta=1, assa=1 / 3, loca=1, detre=1, detpr=1, assre=0.5,
                             asspr=0.5, hota0=np.sqrt(1 / 3), loca0=1)})

    # 8. no predictions at all
    out.append({"name": "empty_predictions", "frames": [frame([(1, a_at(t))], []) for t in range(3)],
                "derivation": "no tracker box: TrackEval's early return, FN 3, every score 0, LocA 1",
                "hand": dict(hota=0, deta=0, assa=0, loca=1, detre=0, detpr=0, assre=0, asspr=0, hota0=0, loca0=1)})

    # 9. the global alignment, not the frame's nearest box, decides the match
    v = 15 / N
    out.append({"name": "alignment_over_proximity",
                "frames": [frame([(1, a_at(t))],
                                 [(11, shift(a_at(t), 0.5))] + ([(12, shift(a_at(t), 0.25))] if t == 3 else []))
                           for t in T],
                "derivation": "pred 11 at sim 0.75 in 4 frames, pred 12 at sim 0.875 in frame 3 only; alignment "
                              "(1,11) = 3.4615/(8-3.4615) = 0.763 beats (1,12) = 0.5385/(5-0.5385) = 0.121, so "
                              "frame 3 matches 11 (score 0.572 vs 0.106): at the 15 alphas <= 0.75 TP 4, FP 1, "
                              "AssA 1, DetA 4/5; none after: HOTA = 15 sqrt(0.8)/19, LocA = (15*0.75 + 4)/19 "
                              "(matching the nearest box would give AssA 0.5125)",
                "hand": dict(hota=v * np.sqrt(0.8), deta=v * 0.8, assa=v, loca=(15 * 0.75 + 4) / N, detre=v,
                             detpr=v * 0.8, assre=v, asspr=v, hota0=np.sqrt(0.8), loca0=0.75)})

    # 10. two sequences combined: TP-weighted AssA and LocA
    seq1 = [frame([(1, a_at(t))], [(11, shift(a_at(t), 1.0))]) for t in range(2)]
    seq2 = [frame([(1, a_at(t))], [(11 if t < 2 else 12, a_at(t))]) for t in T]
    out.append({"name": "two_sequences_weighted", "sequences": [seq1, seq2],
                "derivation": "seq 1: 2 frames at sim 0.5; seq 2: id_switch_halfway. alphas <= 0.5 (10): TP 6, "
                              "AssA = (1*2 + 0.5*4)/6 = 2/3, LocA = (0.5*2 + 1*4)/6 = 5/6, DetA 1; alphas > 0.5 "
                              "(9): TP 4, FN 2, FP 2, DetA 1/2, AssA 1/2, HOTA 1/2, LocA 1; "
                              "HOTA = (10 sqrt(2/3) + 9/2)/19",
                "hand": dict(hota=mean_over(np.sqrt(2 / 3), 10, 0.5), deta=mean_over(1, 10, 0.5),
                             assa=mean_over(2 / 3, 10, 0.5), loca=mean_over(5 / 6, 10, 1.0),
                             detre=mean_over(1, 10, 4 / 6), detpr=mean_over(1, 10, 4 / 6),
                             assre=mean_over(2 / 3, 10, 0.5), asspr=1, hota0=np.sqrt(2 / 3), loca0=5 / 6)})

    # 11. three sequences: perfect, ground truth only, predictions only
    seq1 = [frame([(1, a_at(t))], [(11, a_at(t))]) for t in range(2)]
    seq2 = [frame([(1, a_at(t))], []) for t in range(3)]
    seq3 = [frame([], [(11, a_at(t))]) for t in range(2)]
    out.append({"name": "three_sequences_empty_sides", "sequences": [seq1, seq2, seq3],
                "derivation": "TP 2 (seq 1), FN 3 (seq 2), FP 2 (seq 3): DetA = 2/7, DetRe = 2/5, DetPr = 2/4; "
                              "AssA 1 (only seq 1 has TP weight), LocA 1; HOTA = sqrt(2/7)",
                "hand": dict(hota=np.sqrt(2 / 7), deta=2 / 7, assa=1, loca=1, detre=0.4, detpr=0.5, assre=1,
                             asspr=1, hota0=np.sqrt(2 / 7), loca0=1)})
    return out


def as_frames(frames):
    return [([b[0] for b in f["gt"]], [b[1:] for b in f["gt"]], [b[0] for b in f["pred"]], [b[1:] for b in f["pred"]])
            for f in frames]


def expected(case):
    seqs = case["sequences"] if "sequences" in case else [case["frames"]]
    s = ntr.hota_summary(ntr.hota_combine([ntr.hota_sequence(as_frames(f)) for f in seqs]))
    return {k: float(s[k]) for k in EXPECTED_KEYS}


def main():
    out = []
    for c in cases():
        e = expected(c)
        hand = c.pop("hand", None)
        if hand is not None:
            for k in EXPECTED_KEYS:
                if abs(e[k] - float(hand[k])) > 1e-12:
                    raise SystemExit("%s: %s = %r, by hand %r" % (c["name"], k, e[k], float(hand[k])))
        case = {"name": c["name"]}
        case.update({k: c[k] for k in ("frames", "sequences") if k in c})
        case["expected"] = e
        if "derivation" in c:
            case["derivation"] = c["derivation"]
        out.append(case)
    path = os.path.join(HERE, "..", "tests", "data", "reference_hota.json")
    with open(path, "w") as f:
        f.write('{"format": "pnp-hota-reference", "version": 1, "cases": [\n' + ",\n".join(json.dumps(c) for c in out) + "\n]}\n")
    print("wrote %d cases to %s" % (len(out), os.path.normpath(path)))


if __name__ == "__main__":
    main()
