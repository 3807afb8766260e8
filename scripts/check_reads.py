#!/usr/bin/env python3
"""Run the README's "Reading a sweep's folder" block on a result folder and
check that pandas, polars and DuckDB agree with each other and with the
manifest.

    python3 scripts/check_reads.py results/paper-table2

The block is taken from README.md as it stands (the first ```python block
after the heading "#### Reading a sweep's folder"), with its `folder`
replaced by the argument, so the documented reads cannot drift from what
works. Needs `pip install pandas polars duckdb pyarrow`. Exit code 0 when
every check holds.
"""

import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def readme_block() -> str:
    with open(os.path.join(HERE, "..", "README.md")) as f:
        text = f.read()
    start = text.index("#### Reading a sweep's folder")
    m = re.search(r"```python\n(.*?)```", text[start:], re.S)
    if not m:
        raise SystemExit("README.md: no python block after \"#### Reading a sweep's folder\"")
    return m.group(1)


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    folder = sys.argv[1].rstrip("/")
    code = readme_block()
    code, n = re.subn(r'^folder = ".*"$', f"folder = {folder!r}", code, flags=re.M)
    if n != 1:
        raise SystemExit("README block: expected one `folder = \"...\"` line")
    env: dict = {}
    exec(compile(code, "README.md (Reading a sweep's folder)", "exec"), env)

    with open(os.path.join(folder, "_manifest.json")) as f:
        manifest = json.load(f)
    n_points = manifest["n_points"]
    stable = sum(p["stable"] for p in manifest["parts"])
    errors = []

    def expect(what, got, want):
        if got != want:
            errors.append(f"{what}: {got!r}, expected {want!r}")

    expect("pandas: points rows", len(env["points"]), n_points)
    expect("pandas: distinct point_id of the parts", env["rows"]["point_id"].nunique(), n_points)
    expect("polars: rows of the parts", env["df"].height, len(env["rows"]))
    expect("DuckDB: distinct point_id", env["n_points_db"], n_points)
    for name in ("n_stable", "n_stable_pl", "n_stable_db"):
        expect(f"{name} (points with a stable gait)", int(env[name]), stable)
    expect("DuckDB by speed: points", int(env["by_speed"]["points"].sum()), n_points)
    near = env["rows"][(env["rows"].speed - 0.85).abs() < 1e-9]
    expect("rows with speed == 0.85 (exact grid values)", len(env["at_085"]), len(near))
    # Units where polars and DuckDB users can see them.
    with open(os.path.join(folder, "_schema.json")) as f:
        schema = json.load(f)
    names = [c["name"] for c in schema["tables"]["parts"]]
    expect("_schema.json parts columns", names, list(env["rows"].columns))
    names = [c["name"] for c in schema["tables"]["points"]]
    expect("_schema.json points columns", names, list(env["points"].columns))
    print(f"{folder}: README reads with pandas, polars and DuckDB: {n_points} points, {stable} stable, "
          f"{len(env['rows'])} rows, {len(env['at_085'])} rows at 0.85 m/s; {len(errors)} problems")
    for e in errors:
        print("  " + e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
