#!/usr/bin/env python3
"""Checks a finished `basin` sweep folder as a user reads it (CI runs it on
`sweeps/basin-table2.toml`): pandas reads the folder (the `_plots/` folder
and `_basins.parquet` are skipped), the cell weights of every mapped point
sum to 1, and `_basins.parquet` agrees with the cells: per point and label
the same fraction, fractions in [0, 1] summing to 1, intervals containing
them."""
import sys

import pandas as pd

folder = sys.argv[1]
cells = pd.read_parquet(folder)
summary = pd.read_parquet(f"{folder}/_basins.parquet")
mapped = cells[cells.status == "ok"]
assert len(mapped) > 0, "no mapped cells"
w = mapped.groupby("point_id").weight.sum()
assert ((w - 1).abs() < 1e-12).all(), w
by_label = mapped.groupby(["point_id", "label"]).weight.sum()
ok = summary[summary.status == "ok"]
for _, r in ok.iterrows():
    f = by_label[(r.point_id, r.label)]
    assert abs(f - r.fraction) < 1e-12, (r.point_id, r.label, f, r.fraction)
    assert 0 <= r.fraction <= 1 and r.ci95_lo <= r.fraction <= r.ci95_hi
total = ok.groupby("point_id").fraction.sum()
assert ((total - 1).abs() < 1e-12).all(), total
print(f"basins: {cells.point_id.nunique()} points, {len(mapped)} cells, {len(ok)} label rows: consistent")
