#!/usr/bin/python3
"""Reference assignments from scipy for the C++ solver's tests (pnpnet/assignment.h).

Writes tests/data/reference_assignment.json: for each case a cost matrix (row-major, null for a
forbidden entry; two decimals, so the file holds the exact values solved), the objective, and
what scipy.optimize.linear_sum_assignment (scipy 1.10, Debian's python3-scipy) gives: the pairs
and their total. Cases with forbidden entries that
leave no full matching are solved the way py-motmetrics 1.4.0 (which the nuScenes devkit uses)
does: forbidden entries become an expensive edge 2 r c + 1 (r = min(shape), c = max |cost| + 1),
and chosen expensive edges are dropped afterwards. The draws are seeded: running the script
twice gives the same file. The file is committed; the C++ tests never run Python.

    /usr/bin/python3 scripts/make_assignment_reference.py
"""
import json
import os

import numpy as np
from scipy.optimize import linear_sum_assignment


def solve(cost, maximize):
    valid = np.isfinite(cost)
    if valid.all():
        rows, cols = linear_sum_assignment(cost, maximize=maximize)
    else:  # py-motmetrics' add_expensive_edges / _exclude_missing_edges, on the minimisation
        work = -cost if maximize else cost.copy()
        c = np.abs(work[valid]).max() + 1 if valid.any() else 1
        work = np.where(valid, work, 2 * min(cost.shape) * c + 1)
        rows, cols = linear_sum_assignment(work)
        keep = valid[rows, cols]
        rows, cols = rows[keep], cols[keep]
    return [[int(r), int(c)] for r, c in zip(rows, cols)], float(cost[rows, cols].sum()) if len(rows) else 0.0


def main():
    rng = np.random.default_rng(20261215)
    cases = []
    shapes = [(20, 30), (30, 20), (50, 50), (32, 64)]
    for rows, cols in shapes:
        for kind in ("dense", "forbidden", "sparse"):
            for maximize in (False, True):
                cost = np.round(rng.normal(0.0, 10.0, size=(rows, cols)), 2)  # short exact decimals for the file
                if kind == "forbidden":  # 20% forbidden: a full matching still exists
                    cost[rng.random((rows, cols)) < 0.2] = np.inf
                if kind == "sparse":     # 92% forbidden: no full matching, the motmetrics way
                    cost[rng.random((rows, cols)) < 0.92] = np.inf
                pairs, total = solve(cost, maximize)
                cases.append({
                    "name": "%s_%dx%d_%s" % (kind, rows, cols, "max" if maximize else "min"),
                    "rows": rows, "cols": cols, "maximize": maximize,
                    "cost": [None if not np.isfinite(v) else round(float(v), 2) for v in cost.ravel()],
                    "pairs": pairs, "total": total,
                })
    out = {"format": "pnp-reference", "version": 1, "source": "scipy %s linear_sum_assignment" % __import__("scipy").__version__,
           "cases": cases}
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data", "reference_assignment.json")
    with open(path, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")
    print("wrote %s: %d cases" % (os.path.normpath(path), len(cases)))


if __name__ == "__main__":
    main()
