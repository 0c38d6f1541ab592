"""Rerun shipped sweeps and check that their results.parquet equal a reference run's exactly.

    python benchmarks/bitwise.py --ref REF_DIR [--names figure1 figure1-smooth compare] [--out DIR]

Each NAME is run as ``mcquad reproduce NAME --quick --engine serial --out OUT/NAME --quiet`` (with
this interpreter, so the mcquad on its path is the one tested) and its ``results.parquet`` is
compared with ``REF_DIR/NAME/results.parquet``: same columns in the same order, same dtypes, rows
sorted by their keys, every value equal (NaN equal to NaN).  The first difference is printed.
Exit status 0 when every name matches, 1 otherwise.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

KEYS = ["env", "method", "param", "budget", "trial"]


def _sorted(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values(KEYS, kind="stable").reset_index(drop=True)


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def first_difference(ours: pd.DataFrame, ref: pd.DataFrame) -> str | None:
    """None when the two tables are equal exactly, else one line describing the first difference."""
    if list(ours.columns) != list(ref.columns):
        return f"columns differ: {list(ours.columns)} vs {list(ref.columns)}"
    if len(ours) != len(ref):
        return f"{len(ours)} rows vs {len(ref)} in the reference"
    a, b = _sorted(ours), _sorted(ref)
    for col in a.columns:
        if a[col].dtype != b[col].dtype:
            return f"column {col!r}: dtype {a[col].dtype} vs {b[col].dtype}"
        x, y = a[col].to_numpy(), b[col].to_numpy()
        same = (x == y) | (pd.isna(x) & pd.isna(y)) if x.dtype.kind in "fc" else (x == y)
        if not np.all(same):
            i = int(np.argmin(same))
            keys = ", ".join(f"{k}={_plain(a.at[i, k])!r}" for k in KEYS)
            return f"column {col!r} at ({keys}): {_plain(x[i])!r} vs {_plain(y[i])!r} in the reference"
    try:
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    except AssertionError as e:
        return str(e).splitlines()[0]
    return None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ref", required=True, help="directory holding NAME/results.parquet for each name")
    p.add_argument("--names", nargs="+", default=["figure1", "figure1-smooth", "compare"])
    p.add_argument("--out", default=None, help="where to run (default: a temporary directory)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        bad = 0
        for name in args.names:
            run = out / name
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "mcquad", "reproduce", name, "--quick", "--engine", "serial",
                   "--out", str(run), "--quiet"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            diff = first_difference(pd.read_parquet(run / "results.parquet"),
                                    pd.read_parquet(Path(args.ref) / name / "results.parquet"))
            print(f"{name}: {'identical' if diff is None else 'DIFFERENT: ' + diff} "
                  f"({time.perf_counter() - t0:.1f} s)")
            bad += diff is not None
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
