#!/usr/bin/env python3
"""Query a sweep's result folder (all shards together) with DuckDB or polars.

    python3 scripts/query_results.py results/paper-table2            # DuckDB
    python3 scripts/query_results.py results/paper-table2 --polars

The folder holds part files `part-*.parquet` (one row per point, see
docs/sweep.md); temporary files of a running sweep end in `.tmp` and are not
matched by the glob, so a folder can be queried while the sweep runs.

The same in the DuckDB shell:

    -- stable gaits by controller and speed
    SELECT hip, speed, count(*) AS points, sum(stable::INT) AS stable,
           min(max_nontrivial) AS best_max_multiplier
    FROM read_parquet('results/paper-table2/part-*.parquet')
    GROUP BY hip, speed ORDER BY hip, speed;

    -- why points failed
    SELECT coalesce(failure_reason, status) AS reason, count(*) AS n
    FROM read_parquet('results/paper-table2/part-*.parquet')
    WHERE status <> 'converged' GROUP BY reason ORDER BY n DESC;

    -- the spec of the results (key-value metadata of any part)
    SELECT key, value FROM parquet_kv_metadata('results/paper-table2/part-*.parquet')
    WHERE key = 'fmch.spec_hash';

pandas: pd.read_parquet("results/paper-table2") reads the folder too.
MATLAB: parquetread on each file, or a parquetDatastore on the folder.
"""

import argparse
import sys

SQL = """
SELECT hip, speed, count(*) AS points, sum(CAST(stable AS INT)) AS stable,
       min(max_nontrivial) AS best_max_multiplier
FROM read_parquet('{glob}')
GROUP BY hip, speed ORDER BY hip, speed
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", help="results/<sweep name>")
    ap.add_argument("--polars", action="store_true", help="use polars instead of DuckDB")
    args = ap.parse_args()
    glob = f"{args.folder.rstrip('/')}/part-*.parquet"
    if args.polars:
        import polars as pl

        df = pl.scan_parquet(glob)
        stable = "stable" in df.collect_schema().names()
        out = (
            df.group_by("hip", "speed")
            .agg(
                pl.len().alias("points"),
                (pl.col("stable").cast(pl.Int64).sum() if stable else pl.lit(None)).alias("stable"),
            )
            .sort("hip", "speed")
            .collect()
        )
        print(out)
        fails = (
            df.filter(pl.col("failure_reason").is_not_null())
            .group_by("failure_reason")
            .agg(pl.len().alias("n"))
            .sort("n", descending=True)
            .collect()
        )
        print(fails)
    else:
        import duckdb

        con = duckdb.connect()
        cols = [r[0] for r in con.execute(f"DESCRIBE SELECT * FROM read_parquet('{glob}')").fetchall()]
        if "stable" in cols:
            print(con.sql(SQL.format(glob=glob)))
        else:  # survival sweeps
            print(con.sql(f"SELECT hip, speed, count(*) AS points, avg(steps_survived) AS mean_steps "
                          f"FROM read_parquet('{glob}') GROUP BY hip, speed ORDER BY hip, speed"))
        print(con.sql(f"SELECT coalesce(failure_reason, status) AS reason, count(*) AS n "
                      f"FROM read_parquet('{glob}') GROUP BY reason ORDER BY n DESC"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
