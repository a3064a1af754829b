"""Reading an `scl sweep` directory: summary.csv joined with the metadata of each run's file."""

import glob
import math
import os
import re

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
                "updates_rejected", "optimum_ok", "diverged", "note", "record_level",
                "record_every")


def load_sweep(directory, runs=True):
    """summary.csv of `directory` (or the file itself) as a pandas DataFrame, one row per
    (seed, stage). With `runs`, each row is joined with its run file `<config>-seed<N>.h5` in the
    same directory (or its run in a run pack `<config>-pack.h5` there, `scl sweep --pack`; `file`
    is then 'pack.h5#seed'): `file`, `scl_version`, `complete`, and the stage attributes `stage_name`,
    `dt`, `steps`, `closed_loop_radius`, `updates_accepted`, `updates_rejected`, `optimum_ok`,
    `diverged` (when summary.csv lacks it), `note`, `record_level` and `record_every` (what the
    file keeps; absent in files written before record levels); NaN where a file is missing (a sweep whose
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
    missing = []
    # The directory listed once (not a glob per seed: 10^5 seeds of a merged campaign).
    by_seed = {}
    try:
        names = sorted(os.listdir(base))
    except OSError:
        names = []
    for n in names:
        m = re.search(r"-seed(\d+)\.h5$", n)
        if m:
            by_seed.setdefault(int(m.group(1)), []).append(os.path.join(base, n))
    for config, seed in df[["config", "seed"]].drop_duplicates().itertuples(index=False):
        name = str(config).replace("/", "_")
        candidates = [os.path.join(base, "%s-seed%d.h5" % (config, seed)),
                      os.path.join(base, "%s-seed%d.h5" % (name, seed))]
        candidates += by_seed.get(int(seed), [])
        for file in dict.fromkeys(c for c in candidates if os.path.isfile(c)):
            rows = _stage_rows(file, config, seed, _text, _scalar)
            if rows is not None:  # this config's file (another config's may share the seed)
                meta.extend(rows)
                break
        else:
            missing.append((str(config), int(seed)))
    if missing:  # runs packed by `scl sweep --pack`: each pack's images read once
        import io

        from .pack import Pack, is_pack

        wanted = set(missing)
        # "<config>-pack.h5" (in a subdirectory for a config name with '/'), or any pack here.
        packs = [os.path.join(base, "%s-pack.h5" % c) for c in sorted({c for c, _ in missing})]
        packs += sorted(glob.glob(os.path.join(base, "*-pack.h5")))
        for file in dict.fromkeys(p for p in packs if os.path.isfile(p)):
            if not is_pack(file):
                continue
            pack = Pack(file)
            if not any((c, s) in wanted for c, s in ((pack.config_name, int(x)) for x in pack.seeds)):
                continue
            for seed, image in pack.images():
                if (pack.config_name, seed) in wanted:
                    rows = _stage_rows(io.BytesIO(image), pack.config_name, seed, _text, _scalar,
                                       name="%s#%d" % (file, seed))
                    if rows is not None:
                        meta.extend(rows)
                        wanted.discard((pack.config_name, seed))
    if not meta:
        return df
    m = pd.DataFrame(meta)
    m = m[[c for c in m.columns if c in ("config", "seed", "stage") or c not in df.columns]]
    return df.merge(m, on=["config", "seed", "stage"], how="left")


def _stage_rows(file, config, seed, _text, _scalar, name=None):
    """One dict per stage of `file` (a path or a file-like object, then called `name`), or None
    if it is not readable or of another config."""
    import h5py

    try:
        with h5py.File(file, "r") as f:
            if _text(f.attrs.get("config_name", "")) not in ("", str(config)):
                return None
            common = {"config": config, "seed": seed, "file": file if name is None else name,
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
                            _text(v) if c in ("name", "note", "record_level") else _scalar(v))
                rows.append(row)
            return rows
    except OSError:
        return None


# The safety filter's modes in summary.csv (steps while the filter was active).
FILTER_MODES = ("filter_approve", "filter_suggest", "filter_backup", "filter_last_resort")


def certified_share(df, by=("config", "stage"), z=Z95):
    """Per group: the filter-active steps of all runs (`active`), the certified ones (approve +
    suggest), their share and a 95 % interval that takes runs, not the correlated steps, as the
    independent units (the ratio estimator's standard error, normal approximation, clipped to
    [0, 1]; NaN with fewer than two runs with active steps), as `scl stats` prints it; and the
    share of each mode. Needs summary.csv's filter columns (older 7- to 13-column files lack them)."""
    import pandas as pd

    missing = [c for c in FILTER_MODES if c not in df.columns]
    if missing:
        raise KeyError("summary.csv has no filter columns %s (written before they existed)"
                       % ", ".join(missing))
    rows = []
    for key, g in df.groupby(list(by), sort=True):
        a = g[list(FILTER_MODES)].sum(axis=1).astype(float).to_numpy()
        c = (g["filter_approve"] + g["filter_suggest"]).astype(float).to_numpy()
        total = a.sum()
        row = dict(zip(by, key if isinstance(key, tuple) else (key,)), runs=len(g),
                   active=int(total), certified=int(c.sum()), share=float("nan"),
                   low=float("nan"), high=float("nan"))
        if total > 0:
            share = c.sum() / total
            row["share"] = share
            for mode in FILTER_MODES:
                row[mode.replace("filter_", "") + "_share"] = g[mode].sum() / total
            if (a > 0).sum() >= 2:
                k = float(len(g))
                se = math.sqrt(((c - share * a) ** 2).sum() / (k * (k - 1))) / (total / k)
                row["low"] = max(0.0, share - z * se)
                row["high"] = min(1.0, share + z * se)
        rows.append(row)
    return pd.DataFrame(rows)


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
