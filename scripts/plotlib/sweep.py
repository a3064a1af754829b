"""scripts/plot-sweep: per-stage statistics and figures of one or more `scl sweep` summaries."""

import argparse
import csv
import glob
import math
import os
import sys

import matplotlib.pyplot as plt
import numpy as np

from . import html as H
from .figures import new_figure, note_box, save
from scl_results.sweep import wilson

COLUMNS = ["seed", "stage", "stabilising", "gain_error", "fss_entries", "tracking_rmse",
           "wall_seconds"]


def _float(s):
    s = (s or "").strip().lower()
    if s in ("", "na", "none"):
        return float("nan")
    try:
        return float(s)  # accepts nan, inf, -inf
    except ValueError:
        return float("nan")


class Summary:
    """One summary.csv: rows per (seed, stage)."""

    def __init__(self, path, label):
        self.path = path
        self.label = label
        self.rows = []
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError("%s: missing column(s) %s" % (path, ", ".join(missing)))
            for r in reader:
                try:
                    stage = int(r["stage"])
                except (TypeError, ValueError):
                    continue
                self.rows.append({
                    "seed": r["seed"], "stage": stage,
                    "stabilising": _float(r["stabilising"]),
                    "gain_error": _float(r["gain_error"]),
                    "fss_entries": _float(r["fss_entries"]),
                    "tracking_rmse": _float(r["tracking_rmse"]),
                    "wall_seconds": _float(r["wall_seconds"]),
                })
        self.stages = sorted(set(r["stage"] for r in self.rows))
        self.stage_names = stage_names_near(path)

    def column(self, stage, key):
        return np.array([r[key] for r in self.rows if r["stage"] == stage], dtype=float)

    def stage_label(self, stage):
        n = self.stage_names.get(stage)
        return "%d %s" % (stage, n) if n else str(stage)


def stage_names_near(csv_path):
    """Stage names from one result file next to the summary ({} if none or unreadable)."""
    files = sorted(glob.glob(os.path.join(os.path.dirname(os.path.abspath(csv_path)), "*.h5")))
    if not files:
        return {}
    try:
        import h5py

        from scl_results.pack import Pack, is_pack

        # A result file, or the first run of a run pack (scl sweep --pack).
        single = [f for f in files if not f.endswith("-pack.h5")]
        if single:
            handle = h5py.File(single[0], "r")
        elif is_pack(files[0]) and len(Pack(files[0])) > 0:
            pack = Pack(files[0])
            handle = pack.open(int(pack.seeds[0]))
        else:
            return {}
        with handle as f:
            out = {}
            for k in f.get("stages", {}).keys():
                if k.isdigit():
                    v = f["stages"][k].attrs.get("name", "")
                    out[int(k)] = v.decode() if isinstance(v, bytes) else str(v)
            return out
    except Exception:  # noqa: BLE001
        return {}


def labels_for(paths):
    """Parent directory name of each summary; made unique by prefixing more of the path."""
    parts = [os.path.abspath(p).split(os.sep)[:-1] for p in paths]
    depth = 1
    while True:
        labels = ["/".join(p[-depth:]) or "." for p in parts]
        if len(set(labels)) == len(labels) or depth > max(len(p) for p in parts):
            break
        depth += 1
    if len(set(labels)) != len(labels):
        labels = ["%s #%d" % (l, i + 1) for i, l in enumerate(labels)]
    return labels


def stage_stats(s, stage):
    stab = s.column(stage, "stabilising")
    fss = s.column(stage, "fss_entries")
    n = len(stab)
    k_stab = int(np.nansum(stab > 0.5))
    k_fss = int(np.nansum(fss > 0))
    out = {"label": s.label, "stage": stage, "stage_label": s.stage_label(stage), "runs": n,
           "stab_k": k_stab, "stab_ci": wilson(k_stab, n), "fss_k": k_fss,
           "fss_ci": wilson(k_fss, n)}
    for key in ("gain_error", "tracking_rmse", "wall_seconds"):
        v = s.column(stage, key)
        f = v[np.isfinite(v)]
        out[key] = {
            "n_finite": len(f), "n_nonfinite": int(len(v) - len(f)),
            "median": float(np.median(f)) if len(f) else float("nan"),
            "q1": float(np.percentile(f, 25)) if len(f) else float("nan"),
            "q3": float(np.percentile(f, 75)) if len(f) else float("nan"),
            "min": float(np.min(f)) if len(f) else float("nan"),
            "max": float(np.max(f)) if len(f) else float("nan"),
            "mean": float(np.mean(f)) if len(f) else float("nan"),
            "sum": float(np.sum(f)) if len(f) else float("nan"),
        }
    return out


def all_stages(summaries):
    return sorted(set(st for s in summaries for st in s.stages))


def _xlabels(summaries, stages):
    out = []
    for st in stages:
        names = set(s.stage_names.get(st) for s in summaries if s.stage_names.get(st))
        out.append("%d\n%s" % (st, "/".join(sorted(names))) if names else str(st))
    return out


def _offsets(k, width=0.7):
    if k == 1:
        return [0.0], width
    w = width / k
    return [(-width / 2 + w / 2 + i * w) for i in range(k)], w


def plot_rates(summaries, stats, path):
    stages = all_stages(summaries)
    fig = new_figure("Sweep: stabilising rate and FSS-entry rate per stage (95 % Wilson "
                     "intervals)")
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    offs, _ = _offsets(len(summaries))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, key, title in ((ax1, "stab", "stabilising after the stage"),
                           (ax2, "fss", "runs with FSS entries (fss_entries > 0)")):
        for i, s in enumerate(summaries):
            xs, ps, lo, hi, ks = [], [], [], [], []
            for j, st in enumerate(stages):
                r = next((x for x in stats if x["label"] == s.label and x["stage"] == st), None)
                if r is None or r["runs"] == 0:
                    continue
                p = r[key + "_k"] / r["runs"]
                xs.append(j + offs[i])
                ps.append(p)
                lo.append(max(0.0, p - r[key + "_ci"][0]))
                hi.append(max(0.0, r[key + "_ci"][1] - p))
                ks.append("%d/%d" % (r[key + "_k"], r["runs"]))
            c = colors[i % len(colors)]
            ax.errorbar(xs, ps, yerr=[lo, hi], fmt="o", ms=6, capsize=5, color=c, lw=1.5,
                        label="%s" % s.label)
            crowded = len(summaries) > 2
            for x, p, kk in zip(xs, ps, ks):
                if crowded:  # vertical labels, hanging into the plot, so neighbours don't clash
                    ax.annotate(kk, (x, p), textcoords="offset points",
                                xytext=(3, -7 if p > 0.5 else 7), fontsize=8, color=c,
                                rotation=90, ha="left", va="top" if p > 0.5 else "bottom")
                else:
                    ax.annotate(kk, (x, p), textcoords="offset points", xytext=(6, 4),
                                fontsize=8, color=c)
        ax.set_xticks(range(len(stages)))
        ax.set_xticklabels(_xlabels(summaries, stages))
        ax.set_xlim(-0.6, len(stages) - 0.4)
        ax.set_ylim(-0.03, 1.08)
        ax.set_xlabel("stage")
        ax.set_title(title, fontsize=10)
    ax1.set_ylabel("fraction of runs")
    ax1.legend(loc="lower left", fontsize=9, title="config (directory)", title_fontsize=9)
    return save(fig, path)


def plot_distribution(summaries, stats, key, title, unit, path):
    stages = all_stages(summaries)
    fig = new_figure("Sweep: %s per stage" % title)
    ax = fig.add_subplot(1, 1, 1)
    offs, w = _offsets(len(summaries))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rng = np.random.default_rng(0)
    allf = []
    data = []
    for i, s in enumerate(summaries):
        for j, st in enumerate(stages):
            v = s.column(st, key) if st in s.stages else np.zeros(0)
            f = v[np.isfinite(v)]
            allf.append(f)
            data.append((i, j, f, int(len(v) - len(f))))
    allv = np.concatenate(allf) if allf else np.zeros(0)
    pos = allv[allv > 0]
    # Log scale for the gain error (spans decades by nature) and for anything spanning more
    # than a factor 20; values ≤ 0 cannot be drawn there and are counted above the boxes.
    use_log = bool(pos.size) and (key == "gain_error" or pos.max() / pos.min() > 20)
    notes = []
    for i, j, f, bad in data:
        c = colors[i % len(colors)]
        x = j + offs[i]
        shown = f[f > 0] if use_log else f
        if shown.size:
            bp = ax.boxplot([shown], positions=[x], widths=w * 0.8, patch_artist=True,
                            showfliers=False, manage_ticks=False)
            for b in bp["boxes"]:
                b.set(facecolor=c, alpha=0.25, edgecolor=c)
            for part in ("whiskers", "caps", "medians"):
                for l in bp[part]:
                    l.set(color=c, lw=1.3)
            jitter = (rng.random(shown.size) - 0.5) * w * 0.5
            ax.plot(x + jitter, shown, "o", ms=3.5, color=c, alpha=0.7)
        extra = []
        if bad:
            extra.append("%d nan/inf" % bad)
        if use_log and (f <= 0).any():
            extra.append("%d ≤ 0" % int((f <= 0).sum()))
        if extra:
            notes.append((x, ", ".join(extra), c))
    if use_log:
        ax.set_yscale("log")
    if notes:  # head room for the boxed counts
        lo, hi = ax.get_ylim()
        if use_log and lo > 0:
            ax.set_ylim(lo, hi * (hi / lo) ** 0.15)
        else:
            ax.set_ylim(lo, hi + 0.15 * (hi - lo))
    for x, t, c in notes:
        ax.text(x, 0.985, t.replace(", ", "\n"), transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=8, color=c,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec=c, alpha=0.85))
    if not allv.size:
        note_box(ax, "no finite values")
    ax.set_xticks(range(len(stages)))
    ax.set_xticklabels(_xlabels(summaries, stages))
    ax.set_xlim(-0.6, len(stages) - 0.4)
    ax.set_xlabel("stage")
    ax.set_ylabel("%s%s%s" % (key, " [%s]" % unit if unit else "",
                              " (log scale)" if use_log else ""))
    ax.set_title("box: quartiles, whiskers 1.5 IQR, dots: runs" +
                 ("; boxed counts: values not drawn" if notes else ""), fontsize=10)
    handles = [plt.Line2D([], [], color=colors[i % len(colors)], marker="o", ls="",
                          label=s.label) for i, s in enumerate(summaries)]
    ax.legend(handles=handles, loc="best", fontsize=9, title="config (directory)",
              title_fontsize=9)
    return save(fig, path)


FIGURES = [
    ("rates", "stabilising rate and FSS-entry rate per stage with 95 % Wilson intervals",
     lambda sm, st, p: plot_rates(sm, st, p)),
    ("gain_error", "final relative gain error ‖K−K*‖/‖K*‖ per stage",
     lambda sm, st, p: plot_distribution(sm, st, "gain_error", "final relative gain error "
                                         "‖K − K*‖/‖K*‖", "", p)),
    ("tracking_rmse", "tracking RMSE per stage",
     lambda sm, st, p: plot_distribution(sm, st, "tracking_rmse", "tracking RMSE", "", p)),
    ("wall_seconds", "wall-clock time per stage",
     lambda sm, st, p: plot_distribution(sm, st, "wall_seconds", "wall-clock time", "s", p)),
]


def _ci(ci):
    return "[%.3f, %.3f]" % ci


def _dist(d):
    if not d["n_finite"]:
        return "—"
    return "%.3g [%.3g, %.3g]" % (d["median"], d["q1"], d["q3"])


def write_index(summaries, stats, out, produced):
    body = ["<p>Summaries:</p><ul>"]
    for s in summaries:
        body.append("<li><b>%s</b>: %s (%d rows, %d runs)</li>" % (
            H.esc(s.label), H.esc(os.path.abspath(s.path)), len(s.rows),
            len(set(r["seed"] for r in s.rows))))
    body.append("</ul>")
    header = ["config", "stage", "runs", "stabilising", "rate", "95 % CI", "FSS entered",
              "rate", "95 % CI", "gain_error median [IQR]", "gain_error nan/inf",
              "tracking_rmse median [IQR]", "wall_seconds median [IQR]", "wall_seconds total"]
    rows = []
    for r in stats:
        n = max(1, r["runs"])
        rows.append([r["label"], r["stage_label"], r["runs"], "%d/%d" % (r["stab_k"], r["runs"]),
                     "%.3f" % (r["stab_k"] / n), _ci(r["stab_ci"]),
                     "%d/%d" % (r["fss_k"], r["runs"]), "%.3f" % (r["fss_k"] / n),
                     _ci(r["fss_ci"]), _dist(r["gain_error"]), r["gain_error"]["n_nonfinite"],
                     _dist(r["tracking_rmse"]), _dist(r["wall_seconds"]),
                     H.fmt(r["wall_seconds"]["sum"], "%.3g")])
    body.append("<h2>Per-stage statistics</h2>")
    body.append(H.table(header, rows, left=(0, 1)))
    body.append("<p>Rates: fraction of runs; intervals are 95 % Wilson score intervals. "
                "Distributions over the runs with a finite value (median and interquartile "
                "range).</p>")
    body.append("<h2>Figures</h2>")
    body += [H.figure(f, c) for f, c in produced]
    with open(os.path.join(out, "index.html"), "w", encoding="utf-8") as f:
        f.write(H.page("Sweep summary: " + ", ".join(s.label for s in summaries),
                       "\n".join(body)))


def write_stats_csv(stats, path):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["config", "stage", "runs", "stabilising", "stabilising_rate",
                    "stabilising_ci_low", "stabilising_ci_high", "fss_runs", "fss_rate",
                    "fss_ci_low", "fss_ci_high", "gain_error_median", "gain_error_q1",
                    "gain_error_q3", "gain_error_nonfinite", "tracking_rmse_median",
                    "tracking_rmse_q1", "tracking_rmse_q3", "wall_seconds_median",
                    "wall_seconds_sum"])
        for r in stats:
            n = max(1, r["runs"])
            g, t, s = r["gain_error"], r["tracking_rmse"], r["wall_seconds"]
            w.writerow([r["label"], r["stage"], r["runs"], r["stab_k"], r["stab_k"] / n,
                        r["stab_ci"][0], r["stab_ci"][1], r["fss_k"], r["fss_k"] / n,
                        r["fss_ci"][0], r["fss_ci"][1], g["median"], g["q1"], g["q3"],
                        g["n_nonfinite"], t["median"], t["q1"], t["q3"], s["median"], s["sum"]])


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="scripts/plot-sweep",
        description="Per-stage statistics and figures of scl sweep summaries (summary.csv, one "
                    "per config; each labelled by its directory name).")
    p.add_argument("summaries", nargs="+", metavar="SUMMARY.csv")
    p.add_argument("-o", "--out", required=True, help="output directory")
    p.add_argument("-q", "--quiet", action="store_true")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    labels = labels_for(args.summaries)
    try:
        summaries = [Summary(pth, lab) for pth, lab in zip(args.summaries, labels)]
    except (OSError, ValueError) as e:
        print("scripts/plot-sweep: %s" % e, file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    stats = [stage_stats(s, st) for s in summaries for st in s.stages]
    produced, failed = [], 0
    for stem, caption, fn in FIGURES:
        path = os.path.join(args.out, stem + ".png")
        try:
            if fn(summaries, stats, path):
                produced.append((stem + ".png", caption))
                if not args.quiet:
                    print("scripts/plot-sweep: %s" % path, file=sys.stderr)
        except Exception:  # noqa: BLE001
            import traceback

            failed += 1
            print("scripts/plot-sweep: FAILED %s\n%s" % (stem, traceback.format_exc()),
                  file=sys.stderr)
    write_stats_csv(stats, os.path.join(args.out, "stats.csv"))
    write_index(summaries, stats, args.out, produced)
    if not args.quiet:
        print("scripts/plot-sweep: %s" % os.path.join(args.out, "index.html"), file=sys.stderr)
    return 1 if failed else 0
