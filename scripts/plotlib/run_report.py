"""scripts/plot: figures and an index.html for one scl result file."""

import argparse
import os
import sys
import time
import traceback

from . import html as H
from scl_results.config import StageBounds, stage_bounds
from .figures import RUN_FIGURES, stage_figures
from scl_results.run import Run, load_run  # noqa: F401


def default_out_dir(path):
    base = path[:-3] if path.endswith(".h5") else path
    return base + "-plots"


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="scripts/plot",
        description="Write PNG figures and an index.html for one scl result (HDF5) file.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="figures (1000x600 px): gain_error, radius (all stages), and per stage i\n"
               "  stage<i>-states    positions with references, FSS red, SSS green\n"
               "  stage<i>-attitude  quadrotor: phi/theta/psi in degrees\n"
               "  stage<i>-rates     velocities / angular rates with rate references\n"
               "  stage<i>-inputs    applied and proposed inputs, saturation limits\n"
               "  stage<i>-safety    safety-filter mode\n"
               "  stage<i>-kernel    diag(H) and gain error over the updates\n"
               "  stage<i>-radius    closed-loop spectral radius over the updates\n"
               "  stage<i>-sysid     identified-parameter bounds (if sysid data exist)\n"
               "  stage<i>-gain      final K (agent, supervisor rows *) and K*")
    p.add_argument("result", help="result file (.h5) written by scl run")
    p.add_argument("-o", "--out", help="output directory (default: RESULT without .h5 + "
                   "'-plots/')")
    p.add_argument("--only", help="comma-separated figure names to write, e.g. "
                   "'stage2-states,gain_error' (file names without prefix and .png)")
    p.add_argument("--stages", help="comma-separated stage indices (default: all)")
    p.add_argument("--prefix", default="", help="prefix for the PNG file names")
    p.add_argument("--no-index", action="store_true", help="do not write index.html")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    return p.parse_args(argv)


def summary_rows(run):
    rows = []
    for s in run.stages:
        m = s.metric
        stab = m("stabilising")
        rows.append([
            s.index, s.name, m("steps"),
            "" if stab is None else ("yes" if stab else "NO"),
            H.fmt(m("gain_error"), "%.3g"), H.fmt(m("closed_loop_radius"), "%.4f"),
            m("fss_entries"), H.fmt(m("tracking_rmse"), "%.4g"),
            m("updates_accepted"), m("updates_rejected"), m("interventions"),
            "yes" if m("diverged") else "no", H.fmt(m("wall_seconds"), "%.3g"),
            "; ".join(x for x in (s.note, ("transfer: " + s.transfer_note)
                                  if s.transfer_note else "") if x),
        ])
    return rows


SUMMARY_HEADER = ["stage", "name", "steps", "stabilising", "gain_error", "closed_loop_radius",
                  "fss_entries", "tracking_rmse", "updates accepted", "updates rejected",
                  "interventions", "diverged", "wall_seconds", "note"]


def _bad(rows):
    def bad(r, c):
        v = rows[r][c]
        if c == 3:
            return v == "NO"
        if c == 6:
            return str(v) not in ("0", "None", "")
        if c == 9:
            return str(v) not in ("0", "None", "")
        if c == 11:
            return v == "yes"
        return False
    return bad


def write_index(run, out, produced, prefix):
    body = []
    body.append(H.table(
        ["file", "config name", "seed", "scl_version", "complete", "stages"],
        [[os.path.abspath(run.path), run.config_name, run.seed, run.scl_version,
          "?" if run.complete is None else ("yes" if run.complete else "NO (interrupted)"),
          "%d%s" % (len(run.stages), "" if run.stage_count in (None, len(run.stages))
                    else " of %s" % run.stage_count)]], left=(0, 1)))
    rows = summary_rows(run)
    body.append("<h2>Stages</h2>")
    body.append(H.table(SUMMARY_HEADER, rows, left=(1, 13), bad=_bad(rows)))
    run_figs = [(f, c) for (k, f, c) in produced if k is None]
    if run_figs:
        body.append("<h2>All stages</h2>")
        body += [H.figure(f, c) for f, c in run_figs]
    for s in run.stages:
        figs = [(f, c) for (k, f, c) in produced if k == s.index]
        body.append('<h2 id="stage%d">Stage %d “%s”</h2>' % (s.index, s.index, H.esc(s.name)))
        per = s.tracking_rmse_per_signal
        if per is not None and len(per) and len(per) == len(s.tracking_names):
            body.append(H.table(["tracking error (state-reference)", "RMSE"],
                                [[n, H.fmt(float(v), "%.4g")] for n, v in
                                 zip(s.tracking_names, per)], left=(0,)))
        if s.record_level == "summary":
            body.append("<p>Recorded at the summary level: no per-step series, so the state, "
                        "input, safety and identification figures are left out (rerun the seed "
                        "with <code>scl run --record full</code> for them).</p>")
        elif s.record_level == "decimated":
            body.append("<p>Recorded decimated: the per-step figures show every %d-th step.</p>"
                        % s.record_every)
        if s.note or s.transfer_note:
            body.append("<p>%s</p>" % H.esc("; ".join(x for x in (s.note, s.transfer_note) if x)))
        body += [H.figure(f, c) for f, c in figs]
        if not figs:
            body.append("<p>(no figures for this stage)</p>")
    if run.config_yaml:
        body.append("<h2>Resolved config</h2><details><summary>config (root attribute)"
                    "</summary><pre>%s</pre></details>" % H.esc(run.config_yaml))
    body.append("<p style='color:#777;font-size:0.8em'>made by scripts/plot on %s</p>"
                % H.esc(time.strftime("%Y-%m-%d %H:%M:%S")))
    title = "%s · seed %s" % (run.config_name, run.seed)
    with open(os.path.join(out, "index.html"), "w", encoding="utf-8") as f:
        f.write(H.page(title, "\n".join(body)))


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        run = load_run(args.result)  # a file, or a packed run 'name-pack.h5#seed'
    except Exception as e:  # noqa: BLE001
        print("scripts/plot: cannot read %s: %s" % (args.result, e), file=sys.stderr)
        return 2
    out = args.out or default_out_dir(args.result)
    os.makedirs(out, exist_ok=True)
    only = set(x.strip() for x in args.only.split(",")) if args.only else None
    stages = set(int(x) for x in args.stages.split(",")) if args.stages else None
    bounds = stage_bounds(run.config_yaml)
    produced, failed = [], 0

    def emit(key, stem, caption, fn):
        nonlocal failed
        if only is not None and stem not in only:
            return
        name = args.prefix + stem + ".png"
        path = os.path.join(out, name)
        t0 = time.time()
        try:
            if fn(path):
                produced.append((key, name, caption))
                if not args.quiet:
                    print("scripts/plot: %s (%.1fs)" % (path, time.time() - t0), file=sys.stderr)
        except Exception:  # noqa: BLE001
            failed += 1
            print("scripts/plot: FAILED %s:\n%s" % (name, traceback.format_exc()), file=sys.stderr)

    if len(run.stages) > 0:
        for stem, caption, fn in RUN_FIGURES:
            emit(None, stem, caption, lambda p, fn=fn: fn(run, p))
    for s in run.stages:
        if stages is not None and s.index not in stages:
            continue
        b = bounds[s.index] if s.index < len(bounds) else StageBounds()
        if b.name is not None and b.name != s.name:
            b = next((x for x in bounds if x.name == s.name), StageBounds())
        for key, caption, fn in stage_figures(s):
            emit(s.index, "stage%d-%s" % (s.index, key), "stage %d “%s”: %s" % (s.index, s.name,
                                                                            caption),
                 lambda p, fn=fn, s=s, b=b: fn(run, s, b, p))
    if not args.no_index:
        write_index(run, out, produced, args.prefix)
        if not args.quiet:
            print("scripts/plot: %s" % os.path.join(out, "index.html"), file=sys.stderr)
    if only is not None:
        missing = only - set(n[len(args.prefix):-4] for _, n, _ in produced)
        if missing:
            print("scripts/plot: not produced: %s" % ", ".join(sorted(missing)), file=sys.stderr)
            failed += 1
    return 1 if failed else 0
