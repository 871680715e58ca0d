"""Compare two bitcheck.sh outputs: ``python bitcmp.py OUT_A OUT_B`` prints, for metrics and
evals, the columns that differ, timing columns aside (no two runs share them)."""

import sys

import numpy as np
import pandas as pd


def _same(u: np.ndarray, v: np.ndarray) -> bool:
    try:
        return bool(np.array_equal(u, v, equal_nan=True))
    except TypeError:  # object columns (lists, strings): element by element
        return len(u) == len(v) and all(
            np.array_equal(np.asarray(p), np.asarray(q)) for p, q in zip(u, v)
        )


def main(a: str, b: str) -> None:
    for kind in ("metrics", "evals"):
        keys = ["trial", "iteration"] + (["split"] if kind == "evals" else [])
        x, y = (pd.read_parquet(f"{d}/grid/{kind}").sort_values(keys).reset_index(drop=True)
                for d in (a, b))
        timing = [c for c in x.columns if "time" in c]
        shared = [c for c in x.columns if c in y.columns and c not in timing]
        differ = [c for c in shared if not _same(x[c].to_numpy(), y[c].to_numpy())]
        only = sorted(set(x.columns) ^ set(y.columns))
        print(f"{kind}: {len(x)} rows, {len(shared)} columns compared; timing left out: "
              f"{timing}; differ: {differ or 'none'}; only in one: {only or 'none'}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
