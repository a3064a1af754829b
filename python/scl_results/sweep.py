"""Reading an `scl sweep` directory: summary.csv joined with the metadata of each run's file."""

import glob
import math
import os

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k, n, z=Z95):
    """Wilson score interval for k successes in n trials: (low, high); (nan, nan) for n = 0."""
    if n <= 0:
        return (float("nan"), float("nan"))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    low = 0.0 if k <= 0 else max(0.0, centre - half)
    high = 1.0 if k >= n else min(1.0, centre + half)
    return (low, high)


def read_summary(path):
    """One summary.csv as a DataFrame (every column the file has; booleans stay 0/1)."""
    import pandas as pd

    return pd.read_csv(path, dtype={"config": str})


# Per-stage attributes of the result files joined into load_sweep's table (when present).
_RUN_COLUMNS = ("name", "dt", "steps", "closed_loop_radius", "updates_accepted",
                "updates_rejected", "optimum_ok", "diverged", "note")


def load_sweep(directory, runs=True):
    """summary.csv of `directory` (or the file itself) as a pandas DataFrame, one row per
    (seed, stage). With `runs`, each row is joined with its run file `<config>-seed<N>.h5` in the
    same directory: `file`, `scl_version`, `complete`, and the stage attributes `stage_name`,
    `dt`, `steps`, `closed_loop_radius`, `updates_accepted`, `updates_rejected`, `optimum_ok`,
    `diverged` (when summary.csv lacks it) and `note`; NaN where a file is missing (a sweep whose
    run files were deleted keeps its summary)."""
    import pandas as pd

    from .run import _scalar, _text

    path = directory
    if os.path.isdir(directory):
        path = os.path.join(directory, "summary.csv")
    df = read_summary(path)
    if not runs or df.empty:
        return df
    base = os.path.dirname(os.path.abspath(path))
    meta = []
    for config, seed in df[["config", "seed"]].drop_duplicates().itertuples(index=False):
        name = str(config).replace("/", "_")
        candidates = [os.path.join(base, "%s-seed%d.h5" % (config, seed)),
                      os.path.join(base, "%s-seed%d.h5" % (name, seed))]
        candidates += sorted(glob.glob(os.path.join(base, "*-seed%d.h5" % seed)))
        for file in dict.fromkeys(c for c in candidates if os.path.isfile(c)):
            rows = _stage_rows(file, config, seed, _text, _scalar)
            if rows is not None:  # this config's file (another config's may share the seed)
                meta.extend(rows)
                break
    if not meta:
        return df
    m = pd.DataFrame(meta)
    m = m[[c for c in m.columns if c in ("config", "seed", "stage") or c not in df.columns]]
    return df.merge(m, on=["config", "seed", "stage"], how="left")


def _stage_rows(file, config, seed, _text, _scalar):
    """One dict per stage of `file`, or None if it is not readable or of another config."""
    import h5py

    try:
        with h5py.File(file, "r") as f:
            if _text(f.attrs.get("config_name", "")) not in ("", str(config)):
                return None
            common = {"config": config, "seed": seed, "file": file,
                      "scl_version": _text(f.attrs.get("scl_version", "")),
                      "complete": _scalar(f.attrs.get("complete"))}
            rows = []
            for key in sorted(f.get("stages", {}).keys(), key=lambda k: int(k)):
                at = f["stages"][key].attrs
                row = dict(common, stage=int(key))
                for c in _RUN_COLUMNS:
                    if c in at:
                        v = at[c]
                        row["stage_name" if c == "name" else c] = (
                            _text(v) if c in ("name", "note") else _scalar(v))
                rows.append(row)
            return rows
    except OSError:
        return None


def rates(df, column="stabilising", by=("config", "stage"), z=Z95):
    """Per group: runs n, successes k (column > 0), rate k/n and its Wilson interval."""
    import pandas as pd

    rows = []
    for key, g in df.groupby(list(by), sort=True):
        n = int(g[column].notna().sum())
        k = int((g[column] > 0).sum())
        low, high = wilson(k, n, z)
        rows.append(dict(zip(by, key if isinstance(key, tuple) else (key,)),
                         n=n, k=k, rate=k / n if n else float("nan"), low=low, high=high))
    return pd.DataFrame(rows)
