#!/usr/bin/env python3
"""Check a sweep result folder with pyarrow: schema, metadata, row counts.

    python3 scripts/check_results.py results/paper-table2 [more folders]

Checks, for every folder:
  * every part-*.parquet opens, has the documented columns of its analysis
    in order (parameters first) and the fmch.* key-value metadata;
  * all parts have the same spec hash and schema as each other;
  * the point_id ranges of the parts are disjoint, each part sorted by
    (point_id, gait) and covering its range; when the manifests say every
    part is done, the union is exactly 0..n_points-1;
  * the manifests' point counts match the files;
  * fixed-points values: known statuses, no NaN, a gait state, `stable` and
    multipliers exactly on converged rows, a search effort on failure rows;
  * `_points.parquet` (fixed-points, complete folders): one row per point,
    its n_gaits, n_stable and stable recounted from the parts;
  * `_schema.json` lists the columns the files have.
Exit code 0 when everything holds, 1 otherwise. Needs `pip install pyarrow`.
"""

import glob
import json
import os
import sys

import pyarrow.parquet as pq

PARAMS = ["m", "j", "r_h", "l0", "g", "k_n", "c", "psi0", "k0", "f_n",
          "k_hip", "r_vpp", "gamma", "mu", "alpha0"]
VARIABLES = PARAMS + ["speed"]
PREFIX = (["point_id", "chunk_id", "hip", "leg"] + VARIABLES + [f"i_{v}" for v in VARIABLES]
          + ["i_sample", "status"])
REQUIRED = {
    "fixed-points": ["seed", "formulation", "y_h", "vx", "vy", "phi", "dphi", "residual",
                     "iterations"] + [f"mult{k}_{p}" for k in range(1, 6) for p in ("re", "im")]
                    + ["trivial_re", "trivial_im", "trivial_deviation", "trivial_suspect",
                       "max_nontrivial", "stable", "step_length",
                       "hip_work_negative", "descriptors_failure", "failure_reason", "steps_survived",
                       "speed_drift_per_step", "best_status", "last_y_h", "last_dphi",
                       "seeds_tried", "neighbours_tried", "newton_starts",
                       "map_evaluations", "rhs_evaluations", "error"],
    "survival": ["steps_survived", "failure_reason", "failure_phase", "y_h", "vx", "vy", "phi",
                 "dphi", "mean_speed", "speed_drift_per_step", "rhs_evaluations", "error"],
}
KEYS = ["fmch.sweep", "fmch.analysis", "fmch.spec", "fmch.spec_hash", "fmch.tool_version",
        "fmch.part", "fmch.chunks", "fmch.points", "fmch.n_points"]


STATUSES = {"converged", "exhausted", "no_step", "invalid_params", "internal_error"}


def check_fixed_point_values(parts: list[str]) -> list[str]:
    """Values a user can trust: known statuses; no NaN anywhere; a gait
    state, `stable` and multipliers exactly on converged rows; a failure row
    that says what the search tried."""
    import math
    errors = []
    for path in parts:
        name = os.path.basename(path)
        t = pq.read_table(path).to_pylist()
        for i, r in enumerate(t):
            st = r["status"]
            if st not in STATUSES:
                errors.append(f"{name} row {i}: unknown status {st!r}")
            nan = [k for k, v in r.items() if isinstance(v, float) and not math.isfinite(v)]
            if nan:
                errors.append(f"{name} row {i}: non-finite values in {nan}")
            conv = st == "converged"
            for k in ("y_h", "dphi", "stable", "max_nontrivial", "mult1_re"):
                if (r[k] is not None) != conv:
                    errors.append(f"{name} row {i}: `{k}` = {r[k]!r} with status {st}")
            if st in ("exhausted", "no_step") and not (r["seeds_tried"] or 0) > 0:
                errors.append(f"{name} row {i}: no gait, but no seeds tried")
            if len(errors) > 20:
                return errors
    return errors


def check_schema_file(folder: str, part: str) -> list[str]:
    path = os.path.join(folder, "_schema.json")
    if not os.path.exists(path):
        return [f"{folder}: no _schema.json"]
    with open(path) as f:
        schema = json.load(f)
    names = [c["name"] for c in schema["tables"]["parts"]]
    errors = []
    if names != pq.ParquetFile(part).schema_arrow.names:
        errors.append("_schema.json: parts columns differ from the part files")
    if any(not c.get("unit") for c in schema["tables"]["parts"]):
        errors.append("_schema.json: a column without a unit")
    return errors


def check_points(folder: str, parts: list[str]) -> list[str]:
    """`_points.parquet` against the parts, recounted here."""
    path = os.path.join(folder, "_points.parquet")
    if not os.path.exists(path):
        return [f"{folder}: complete fixed-points folder without _points.parquet"]
    per = {}
    for p in parts:
        t = pq.read_table(p, columns=["point_id", "status", "stable"]).to_pylist()
        for r in t:
            n, s = per.get(r["point_id"], (0, 0))
            conv = r["status"] == "converged"
            per[r["point_id"]] = (n + conv, s + bool(conv and r["stable"]))
    pts = pq.read_table(path).to_pylist()
    errors = []
    if [r["point_id"] for r in pts] != sorted(per):
        errors.append("_points.parquet: point_id is not every point once, in order")
    for r in pts:
        n, s = per.get(r["point_id"], (None, None))
        want_stable = None if not n else s > 0
        if (r["n_gaits"], r["n_stable"], r["stable"]) != (n, s, want_stable):
            errors.append(f"_points.parquet point {r['point_id']}: {r['n_gaits']}, {r['n_stable']}, "
                          f"{r['stable']} against the parts' {n}, {s}, {want_stable}")
            if len(errors) > 10:
                break
    return errors


def check(folder: str) -> list[str]:
    errors = []
    parts = sorted(glob.glob(os.path.join(folder, "part-*.parquet")))
    if not parts:
        return [f"{folder}: no part files"]
    hashes, schemas, ranges = set(), set(), []
    n_points = None
    analysis = None
    rows_total = 0
    for path in parts:
        name = os.path.basename(path)
        try:
            f = pq.ParquetFile(path)
        except Exception as e:  # noqa: BLE001
            errors.append(f"{name}: unreadable: {e}")
            continue
        kv = {k.decode(): v.decode() for k, v in (f.metadata.metadata or {}).items()}
        missing = [k for k in KEYS if k not in kv]
        if missing:
            errors.append(f"{name}: missing metadata {missing}")
            continue
        hashes.add(kv["fmch.spec_hash"])
        analysis = kv["fmch.analysis"]
        n_points = int(kv["fmch.n_points"])
        cols = f.schema_arrow.names
        schemas.add(tuple(cols))
        if cols[: len(PREFIX)] != PREFIX:
            errors.append(f"{name}: columns do not start with {PREFIX}")
        lacking = [c for c in REQUIRED.get(analysis, []) if c not in cols]
        if lacking:
            errors.append(f"{name}: missing columns {lacking}")
        # One row per point and gait (fixed-points with branches = "all" may
        # report several gaits of a point): rows sorted by (point_id, gait),
        # every point of the part's range present.
        key_cols = ["point_id", "gait"] if "gait" in cols else ["point_id"]
        keys = f.read(columns=key_cols)
        ids = keys.column(0).to_pylist()
        gaits = keys.column(1).to_pylist() if len(key_cols) == 2 else [0] * len(ids)
        lo, hi = (int(x) for x in kv["fmch.points"].split("-"))
        pairs = list(zip(ids, gaits))
        if pairs != sorted(pairs) or len(set(pairs)) != len(pairs):
            errors.append(f"{name}: rows not sorted by (point_id, gait) or repeated")
        if sorted(set(ids)) != list(range(lo, hi + 1)):
            errors.append(f"{name}: point_id does not cover {lo}..{hi}")
        if f.metadata.num_rows != len(ids):
            errors.append(f"{name}: row count mismatch")
        rows_total += len(set(ids))
        ranges.append((lo, hi, name))
    if len(hashes) > 1:
        errors.append(f"{folder}: parts of several specs: {sorted(hashes)}")
    if len(schemas) > 1:
        errors.append(f"{folder}: parts with different schemas")
    ranges.sort()
    for (a_lo, a_hi, a), (b_lo, b_hi, b) in zip(ranges, ranges[1:]):
        if b_lo <= a_hi:
            errors.append(f"{a} and {b} overlap")
    manifests = sorted(glob.glob(os.path.join(folder, "_manifest*.json")))
    listed = {}
    for m in manifests:
        with open(m) as fh:
            data = json.load(fh)
        if hashes and data["spec_hash"] not in hashes:
            errors.append(f"{os.path.basename(m)}: spec hash {data['spec_hash']} differs from the parts")
        for rec in data["parts"]:
            listed[rec["file"]] = rec["points"]
        n_parts = data["n_parts"]
    for fname, pts in listed.items():
        p = os.path.join(folder, fname)
        if not os.path.exists(p):
            errors.append(f"manifest lists {fname}, which does not exist")
        else:
            got = len(set(pq.read_table(p, columns=["point_id"]).column(0).to_pylist()))
            if got != pts:
                errors.append(f"{fname}: manifest says {pts} points, the file has {got}")
    if analysis == "fixed-points":
        errors += check_fixed_point_values(parts)
    complete = manifests and len(listed) == n_parts
    errors += check_schema_file(folder, parts[0])
    if analysis == "fixed-points" and complete:
        errors += check_points(folder, parts)
    if complete and rows_total != n_points:
        errors.append(f"{folder}: {rows_total} rows for {n_points} points")
    state = "complete" if complete else "incomplete"
    print(f"{folder}: {analysis}, {len(parts)} parts, {rows_total} of {n_points} points ({state}), "
          f"{len(errors)} problems")
    return errors


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    bad = 0
    for folder in sys.argv[1:]:
        for e in check(folder):
            print("  " + e)
            bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
