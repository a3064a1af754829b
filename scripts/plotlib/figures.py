"""Figures of one scl run (scripts/plot). Each function draws one figure into `path` and returns
True, or returns False (nothing written) when the stage has nothing to show for it."""

import math

import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
from matplotlib.colors import Normalize, SymLogNorm
from matplotlib.patches import Patch

from . import FIG_DPI, FIG_SIZE
from scl_results.run import SAFETY_MODES, UPDATE_STATUS
from scl_results.units import LEVEL, RATE, input_unit, is_quadrotor, reference_unit, state_unit

MAX_POINTS = 4000  # per plotted series (min/max envelope decimation beyond this)
FSS_COLOR = "tab:red"
SSS_COLOR = "tab:green"
REJECT_COLOR = "tab:red"
PLURAL = {"velocity": "velocities", "angular rate": "angular rates", "state": "states",
          "position": "positions", "angle": "angles"}


# --- helpers ------------------------------------------------------------------------------------
def new_figure(title, **kw):
    fig = plt.figure(figsize=FIG_SIZE, dpi=FIG_DPI, layout="constrained", **kw)
    fig.suptitle(title, fontsize=title_size(title))
    return fig


def title_size(title):
    """Figure-title font size that keeps long titles (long config/stage names) inside 10 in."""
    n = len(title)
    return 12 if n <= 100 else max(8, int(12 * 100 / n))


def compact(v, digits=3):
    """Short number text for heat-map cells: 3 significant digits, exponent without '+' or
    leading zeros (-1.04e4)."""
    s = "%.*g" % (digits, v)
    if "e" in s:
        m, e = s.split("e")
        s = "%se%d" % (m, int(e))
    return s


def save(fig, path):
    # With a layout engine set, matplotlib 3.6's savefig renders the whole figure to a throw-away
    # PNG first (only to lay it out) and then again. Run the layout once here and drop the
    # engine for the save: same picture, about half the time.
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(fig, "_layout_engine"):
        try:
            engine.execute(fig)
            fig._layout_engine = None
        except Exception:  # noqa: BLE001 - fall back to matplotlib's own way
            pass
    fig.savefig(path, dpi=FIG_DPI, format="png")
    plt.close(fig)
    return True


def stage_title(run, stage, what):
    return "%s · seed %s · stage %d “%s”: %s" % (run.config_name, run.seed, stage.index,
                                                  stage.name, what)


def finite(a):
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


def decimate(t, y, max_points=MAX_POINTS, stride=False):
    """Min/max envelope decimation: each bucket keeps its smallest and largest sample (in time
    order), so peaks (and FSS excursions) survive. stride=True: every k-th sample (the same
    samples for every series of that length, for bands)."""
    n = len(t)
    if n <= max_points:
        return t, y
    if stride:
        idx = np.unique(np.r_[np.arange(0, n, int(math.ceil(n / max_points))), n - 1])
        return t[idx], np.asarray(y, dtype=float)[idx]
    buckets = max_points // 2
    b = int(math.ceil(n / buckets))
    pad = buckets * b - n
    yy = np.asarray(y, dtype=float)
    lo = np.where(np.isfinite(yy), yy, np.inf)
    hi = np.where(np.isfinite(yy), yy, -np.inf)
    if pad:
        lo = np.concatenate([lo, np.full(pad, np.inf)])
        hi = np.concatenate([hi, np.full(pad, -np.inf)])
    base = np.arange(buckets) * b
    imin = base + np.argmin(lo.reshape(buckets, b), axis=1)
    imax = base + np.argmax(hi.reshape(buckets, b), axis=1)
    idx = np.sort(np.concatenate([imin, imax]))
    idx = idx[idx < n]
    idx = np.unique(idx)
    return t[idx], yy[idx]


def series(stage, values, scale=1.0, max_points=MAX_POINTS, stride=False):
    """(time, values·scale) ready to plot: non-finite values masked, one segment per episode
    (NaN between episodes so the line is broken at the reset), decimated."""
    t = stage.time
    v = np.asarray(values, dtype=float) * scale
    v = np.where(np.isfinite(v), v, np.nan)
    ep = stage.episode
    if ep is None or len(ep) != len(t) or len(t) == 0 or np.all(ep == ep[0]):
        return decimate(t, v, max_points, stride)
    cuts = np.nonzero(np.diff(ep) != 0)[0] + 1
    segs_t, segs_v = [], []
    nseg = len(cuts) + 1
    per = max(200, max_points // nseg)
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)]):
        tt, vv = decimate(t[a:b], v[a:b], per, stride)
        segs_t += [tt, [np.nan]]
        segs_v += [vv, [np.nan]]
    return np.concatenate(segs_t[:-1]), np.concatenate(segs_v[:-1])


def few(t):
    """Markers for series too short to show as a line (a stage of a few steps)."""
    return {"marker": ".", "ms": 5} if len(t) < 50 else {}


def mark_episodes(ax, stage):
    for i, t0 in enumerate(stage.episode_starts):
        ax.axvline(t0, color="0.4", lw=0.8, ls=":", label="episode start" if i == 0 else None)


def time_label(stage):
    return "time [s]" + (" (episodes back to back)" if stage.episode_starts else "")


def grid_shape(n):
    if n <= 3:
        return n, 1
    return int(math.ceil(n / 2)), 2


def note_box(ax, text, loc="center"):
    pos = {"center": (0.5, 0.5, "center", "center"), "top": (0.5, 0.95, "center", "top")}[loc]
    ax.text(pos[0], pos[1], text, transform=ax.transAxes, ha=pos[2], va=pos[3], fontsize=11,
            color="0.25", bbox=dict(boxstyle="round", fc="lightyellow", ec="0.6", alpha=0.9))


def data_range(arrays):
    vals = [finite(a) for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    allv = np.concatenate(vals)
    return float(allv.min()), float(allv.max())


def shade_outside(ax, lower, upper, data_lo_hi, color, label):
    """Shade y < lower and y > upper (the fatal set) and fix the y-limits to show both the data
    and the bounds."""
    lo_hi = [v for v in (lower, upper) if v is not None and math.isfinite(v)]
    rng = data_lo_hi if data_lo_hi else (min(lo_hi, default=-1.0), max(lo_hi, default=1.0))
    ymin = min([rng[0]] + lo_hi)
    ymax = max([rng[1]] + lo_hi)
    if ymax <= ymin:
        ymin, ymax = ymin - 1.0, ymax + 1.0
    pad = 0.08 * (ymax - ymin)
    ymin, ymax = ymin - pad, ymax + pad
    first = True
    far = 10.0 * (ymax - ymin)  # the spans reach past the view (stays shaded if rescaled)
    for edge, span in ((upper, (upper, ymax + far)), (lower, (ymin - far, lower))):
        if edge is None or not math.isfinite(edge):
            continue
        ax.axhspan(span[0], span[1], color=color, alpha=0.15, lw=0, label=label if first else None)
        ax.axhline(edge, color=color, lw=0.9, alpha=0.8)
        first = False
    ax.set_ylim(ymin, ymax)


def sss_columns(stage, bounds):
    """{state: column} of safety/sss_lower/upper, or {} if they are placeholders (N×0) or the
    column count matches neither the fatal-bound states nor all states."""
    lo, up = stage.sss_lower, stage.sss_upper
    if lo is None or up is None or lo.ndim != 2 or lo.shape != up.shape or lo.shape[1] == 0:
        return {}
    k = lo.shape[1]
    fatal = [s for s in (bounds.fatal if bounds else {}) if s in stage.state_names]
    if k == len(fatal):
        return {s: j for j, s in enumerate(fatal)}
    if k == len(stage.state_names):
        return {s: j for j, s in enumerate(stage.state_names)}
    return {}


def symlog_axis(ax, values, linthresh=None):
    """Symmetric log y-axis for data of both signs spanning decades, with at most ~5 labelled
    decades per sign (the default locator labels every decade and they overlap)."""
    a = np.abs(values[values != 0])
    if a.size == 0:
        return
    lo = int(math.floor(math.log10(linthresh if linthresh else a.min())))
    hi = int(math.ceil(math.log10(a.max())))
    lo = max(lo, hi - 12)  # linear zone ≥ 1e-12 of the largest value
    ax.set_yscale("symlog", linthresh=10.0 ** lo, linscale=0.5)
    step = max(1, int(math.ceil((hi - lo) / 4.0)))
    decades = [e for e in range(hi, lo - 1, -step) if e > lo or hi == lo]
    ticks = [10.0 ** e for e in decades]
    pos = [t for t in ticks if t <= a.max() * 10 and (values > 0).any()]
    neg = [-t for t in ticks if (values < 0).any()]
    ymin, ymax = ax.get_ylim()
    allt = sorted(t for t in neg + [0.0] + pos if ymin <= t <= ymax)
    ax.set_yticks(allt)
    ax.set_yticklabels([("0" if t == 0 else ("$%s10^{%d}$" % ("-" if t < 0 else "",
                                                             round(math.log10(abs(t))))))
                        for t in allt])
    ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())


# --- (a, h) states -----------------------------------------------------------------------------
def plot_states(run, stage, bounds, path, kind, angles=None, what=None):
    """States of one kind (LEVEL: positions/angles, RATE: velocities/rates) with the references
    they track, FSS shaded red outside the fatal bounds, SSS green. angles: None = all,
    True = only angles, False = no angles."""
    if not stage.has_time_series() or stage.x is None:
        return False
    names = []
    for s in stage.state_names:
        u = state_unit(s, stage.state_names)
        if u.kind != kind:
            continue
        if angles is not None and u.angle != angles:
            continue
        names.append(s)
    if not names:
        return False
    fatal = bounds.fatal if bounds else {}
    sss = sss_columns(stage, bounds)
    regulated = set(bounds.regulated) if bounds else set()
    primary = [s for s in names if stage.reference_of(s) or s in fatal or s in sss or
               s in regulated]
    others = [s for s in names if s not in primary]
    if len(names) <= 4:  # few enough for a panel each
        primary, others = names, []
    if len(primary) > 8:
        others = primary[8:] + others
        primary = primary[:8]
    panels = [[s] for s in primary] + ([others] if others else [])
    rows, cols = grid_shape(len(panels))
    fig = new_figure(stage_title(run, stage, what or "states"))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    flat = axes.ravel()
    meas_differs = stage.x_meas is not None and stage.x_meas.shape == stage.x.shape and not \
        np.array_equal(stage.x_meas, stage.x, equal_nan=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for p, (ax, group) in enumerate(zip(flat, panels)):
        arrays = []
        u0 = state_unit(group[0], stage.state_names)
        for k, s in enumerate(group):
            j = stage.state_column(s)
            u = state_unit(s, stage.state_names)
            c = colors[(k if len(group) > 1 else p) % len(colors)]
            if meas_differs:
                tm, ym = series(stage, stage.x_meas[:, j], u.scale)
                ax.plot(tm, ym, color="0.45", lw=0.7, alpha=0.5, label="%s measured" % s)
            tt, yy = series(stage, stage.x[:, j], u.scale)
            ax.plot(tt, yy, color=c, lw=1.2, label=s, **few(tt))
            arrays.append(yy)
            ref = stage.reference_of(s)
            if ref is not None and stage.r is not None:
                rj = stage.reference_column(ref)
                tr, yr = series(stage, stage.r[:, rj], reference_unit(ref, stage).scale)
                ax.plot(tr, yr, color="black", lw=1.1, ls="--", label="%s (reference)" % ref,
                        **few(tr))
                arrays.append(yr)
            if s in sss:
                jj = sss[s]
                lo = np.where(np.isfinite(stage.sss_lower[:, jj]), stage.sss_lower[:, jj], np.nan)
                hi = np.where(np.isfinite(stage.sss_upper[:, jj]), stage.sss_upper[:, jj], np.nan)
                tl, yl = series(stage, lo, u.scale, max_points=2000, stride=True)
                th, yh = series(stage, hi, u.scale, max_points=2000, stride=True)
                ax.fill_between(tl, yl, yh, color=SSS_COLOR, alpha=0.2, lw=0, label="SSS (safe)")
                arrays += [yl, yh]
        typical = []
        if len(group) == 1 and group[0] in fatal:
            lo, hi = fatal[group[0]]
            sc = u0.scale
            shade_outside(ax, lo * sc, hi * sc, data_range(arrays), FSS_COLOR, "FSS (fatal)")
            typical += [abs(v * sc) for v in (lo, hi) if math.isfinite(v) and v != 0]
        mark_episodes(ax, stage)
        ref = stage.reference_of(group[0]) if len(group) == 1 else None
        if len(group) == 1:
            title = "%s%s" % (group[0], (" tracking " + ref) if ref else "")
            if not ref and group[0] in regulated:
                title += " (regulated to 0)"
                ax.axhline(0.0, color="black", lw=1.0, ls="--", label="target 0")
        else:
            title = "other " + PLURAL.get(u0.quantity, u0.quantity + "s")
        # A diverging state squashes everything into a flat line: switch to a symmetric log
        # axis whose linear part spans the typical size (FSS bound, reference, early data).
        vals = np.concatenate([finite(a) for a in arrays]) if arrays else np.zeros(0)
        if vals.size:
            early = np.concatenate([finite(a[: max(1, len(a) // 10)]) for a in arrays])
            if early.size:
                typical.append(float(np.percentile(np.abs(early), 95)))
            typ = max(typical) if typical and max(typical) > 0 else 0.0
            if typ > 0 and np.max(np.abs(vals)) > 1000 * typ:
                symlog_axis(ax, vals, linthresh=typ)
                title += " (symmetric log scale: diverging)"
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(u0.label())
        ax.legend(loc="upper right", ncol=min(4, max(1, len(ax.get_legend_handles_labels()[0]))),
                  fontsize=8, framealpha=0.8)
    for ax in flat[len(panels):]:
        ax.set_visible(False)
    for c in range(cols):
        col_axes = [a for a in axes[:, c] if a.get_visible()]
        if col_axes:
            col_axes[-1].set_xlabel(time_label(stage))
            col_axes[-1].tick_params(labelbottom=True)
    return save(fig, path)


# --- (b) inputs --------------------------------------------------------------------------------
def plot_inputs(run, stage, bounds, path):
    if not stage.has_time_series() or stage.u is None or stage.u.shape[1] == 0:
        return False
    m = stage.u.shape[1]
    rotors = all(n.startswith("Omega") for n in stage.input_names)
    rows, cols = grid_shape(m)
    what = "rotor speeds" if rotors else "inputs"
    fig = new_figure(stage_title(run, stage, what + " (applied u, proposed u_a, saturation)"))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    flat = axes.ravel()
    lower = bounds.input_lower if bounds else None
    upper = bounds.input_upper if bounds else None
    if lower is not None and len(lower) != m:
        lower = upper = None
    same = stage.u_agent is not None and stage.u_agent.shape == stage.u.shape
    for j in range(m):
        ax = flat[j]
        name = stage.input_names[j]
        u = input_unit(name)
        sup = name in stage.supervisor_input_names
        proposed = None
        if stage.u_agent is not None and stage.u_agent.shape == stage.u.shape and not \
                np.array_equal(stage.u_agent[:, j], stage.u[:, j], equal_nan=True):
            ta, ya = series(stage, stage.u_agent[:, j], u.scale)
            ax.plot(ta, ya, color="tab:orange", lw=0.6, alpha=0.6,
                    label="proposed (supervisor)" if sup else "proposed u_a")
            proposed = ya
            same_j = False
        else:
            same_j = same
        tt, yy = series(stage, stage.u[:, j], u.scale)
        ax.plot(tt, yy, color="tab:blue", lw=0.8,
                label="applied" + (" (= proposed)" if same_j else ""), **few(tt))
        clipped = ""
        if lower is not None:
            lo_hi = [v * u.scale for v in (lower[j], upper[j]) if math.isfinite(v)]
            first = True
            for v in lo_hi:
                ax.axhline(v, color=FSS_COLOR, ls="--", lw=1.0,
                           label="saturation" if first else None)
                first = False
            # The view shows the applied input and the limits; a proposed input far outside
            # them (a diverging policy) would squash everything else, so it is clipped.
            rng = data_range([yy] + ([proposed] if proposed is not None else []))
            ra = data_range([yy])
            if rng and lo_hi:
                width = (max(lo_hi) - min(lo_hi)) if len(lo_hi) == 2 else abs(lo_hi[0]) or 1.0
                width = width or 1.0
                lim_lo = min([ra[0] if ra else lo_hi[0]] + lo_hi) - 0.5 * width
                lim_hi = max([ra[1] if ra else lo_hi[0]] + lo_hi) + 0.5 * width
                ymin, ymax = max(rng[0], lim_lo), min(rng[1], lim_hi)
                ymin, ymax = min([ymin] + lo_hi), max([ymax] + lo_hi)
                pad = 0.08 * (ymax - ymin if ymax > ymin else 1.0)
                ax.set_ylim(ymin - pad, ymax + pad)
                if rng[0] < ymin - pad or rng[1] > ymax + pad:
                    clipped = "; proposed clipped, range [%.3g, %.3g] %s" % (rng[0], rng[1],
                                                                              u.unit)
        mark_episodes(ax, stage)
        ax.set_title(name + (" (supervisor)" if sup else "") + clipped, fontsize=10)
        ax.set_ylabel(u.label())
        ax.legend(loc="upper right", ncol=3, fontsize=8, framealpha=0.8)
    for ax in flat[m:]:
        ax.set_visible(False)
    for c in range(cols):
        col_axes = [a for a in axes[:, c] if a.get_visible()]
        if col_axes:
            col_axes[-1].set_xlabel(time_label(stage))
            col_axes[-1].tick_params(labelbottom=True)
    if lower is None:
        t = stage_title(run, stage, what + " (no input bounds in the config)")
        fig.suptitle(t, fontsize=title_size(t))
    return save(fig, path)


# --- (c) safety filter -------------------------------------------------------------------------
def plot_safety(run, stage, bounds, path):
    mode = stage.safety_mode
    if mode is None or not stage.has_time_series() or len(mode) != len(stage.time):
        return False
    interventions = stage.metric("interventions")
    fig = new_figure(stage_title(run, stage, "safety-filter mode (interventions: %s)"
                                 % ("?" if interventions is None else interventions)))
    gs = fig.add_gridspec(1, 2, width_ratios=[3, 1])
    ax = fig.add_subplot(gs[0, 0])
    axb = fig.add_subplot(gs[0, 1])
    m = mode.astype(int)
    codes = sorted(set(SAFETY_MODES) | set(np.unique(m).tolist()))
    # Steps: decimation by envelope keeps every mode switch visible at this resolution.
    tt, mm = series(stage, m.astype(float))
    ax.plot(tt, mm, drawstyle="steps-post", color="tab:purple", lw=1.0)
    ax.set_yticks(codes)
    ax.set_yticklabels(["%d %s" % (c, SAFETY_MODES.get(c, "")) for c in codes])
    ax.set_ylim(min(codes) - 0.5, max(codes) + 0.5)
    ax.set_xlabel(time_label(stage))
    ax.set_ylabel("mode")
    mark_episodes(ax, stage)
    counts = [(m == c).sum() for c in codes]
    frac = np.array(counts, dtype=float) / max(1, len(m))
    axb.barh(codes, frac, color="tab:purple", alpha=0.7)
    axb.set_yticks(codes)
    axb.set_yticklabels([SAFETY_MODES.get(c, str(c)) for c in codes])
    axb.set_ylim(min(codes) - 0.5, max(codes) + 0.5)
    axb.set_xlim(0, 1.05)
    axb.set_xlabel("fraction of steps")
    axb.set_title("time share", fontsize=10)
    if np.all(m == -1):
        note_box(ax, "safety filter inactive\n(mode −1 at every step)")
    ax.set_title("mode per step (−1 inactive, 0 approve, 1 suggest, 2 backup, 3 last resort)",
                 fontsize=9)
    return save(fig, path)


# --- (d) kernel ---------------------------------------------------------------------------------
def _status_markers(ax, idx, values, status):
    """Accepted updates as dots, rejected ones as red crosses (one legend entry per status)."""
    acc = status == 1
    ax.plot(idx[acc], values[acc], "o", ms=3.5, color="tab:blue", label="accepted update")
    markers = {2: ("x", REJECT_COLOR), 3: ("+", "darkorange"), 4: ("D", "purple"),
               5: ("s", "brown")}
    for code in sorted(set(status[~acc].tolist())):
        sel = status == code
        mk, col = markers.get(code, ("v", "black"))
        ax.plot(idx[sel], values[sel], mk, ms=7 if mk in "x+" else 5, mew=1.8, color=col,
                mfc="none" if mk not in "x+" else col,
                label="rejected: %s" % UPDATE_STATUS.get(code, "status %d" % code))


def _safe_log_values(v):
    v = np.asarray(v, dtype=float)
    out = np.where(np.isfinite(v) & (v > 0), v, np.nan)
    return out


def plot_kernel(run, stage, bounds, path):
    U = stage.n_updates
    H = stage.kernel_H
    fig = new_figure(stage_title(run, stage, "kernel diagonal and gain error over the updates"))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    if U == 0 or ((H is None or H.shape[0] != U) and stage.record_level != "summary"):
        for ax in (ax1, ax2):
            note_box(ax, "no kernel update attempted in this stage")
            ax.set_xticks([])
            ax.set_yticks([])
        ax2.set_xlabel("kernel update")
        return save(fig, path)
    status = stage.kernel_status.astype(int)
    idx = np.arange(1, U + 1)
    if H is None or H.shape[0] != U:  # summary level: the update history without H
        note_box(ax1, "summary level: no per-update kernel H in this file\n"
                 "(record: full or decimated keeps it)")
        ax1.set_yticks([])
        _plot_gain_error_axis(ax2, stage, idx, U, status)
        return save(fig, path)
    d = H.shape[1]
    names = (stage.kernel_names + ["z%d" % k for k in range(d)])[:d]
    diag = np.einsum("kii->ki", H)
    x_all = idx
    if stage.initial_H is not None and stage.initial_H.shape == (d, d):
        diag = np.vstack([np.diag(stage.initial_H)[None, :], diag])
        x_all = np.r_[0, idx]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    if d > len(colors):
        colors = [plt.get_cmap("tab20")(k) for k in (0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 1, 3, 5,
                                                      7, 9, 11, 13, 15, 17, 19)]
    positive = np.all(finite(diag) > 0)
    def style(name):
        if name in stage.reference_names:
            return "--"
        if name in stage.agent_input_names or name in stage.input_names:
            return "-."
        return "-"

    for k in range(d):
        ax1.plot(x_all, diag[:, k], color=colors[k % len(colors)], lw=1.3, ls=style(names[k]),
                 marker=".", ms=3, label=names[k])
    if stage.optimum_H is not None and stage.optimum_H.shape == (d, d) and d <= 12:
        for k in range(d):
            ax1.axhline(stage.optimum_H[k, k], color=colors[k % len(colors)], lw=0.8, ls=":",
                        alpha=0.8)
        ax1.plot([], [], color="0.3", ls=":", label="H* (DARE)")
    if positive:
        ax1.set_yscale("log")
    else:
        symlog_axis(ax1, finite(diag))
        ax1.axhline(0.0, color="0.3", lw=0.8)
    for k in idx[status != 1]:
        ax1.axvspan(k - 0.4, k + 0.4, color=REJECT_COLOR, alpha=0.15, lw=0)
    ax1.set_ylabel("diag(H)")
    ax1.set_title("kernel diagonal (update 0 = initial kernel; red bands: rejected updates)",
                  fontsize=10)
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=1 if d <= 12 else 2,
               fontsize=8, title="Z entry", title_fontsize=8)

    _plot_gain_error_axis(ax2, stage, idx, U, status)
    return save(fig, path)


def _plot_gain_error_axis(ax2, stage, idx, U, status):
    ge = _safe_log_values(stage.kernel_gain_error) if stage.kernel_gain_error is not None else None
    if ge is not None and len(ge) == U and np.isfinite(ge).any():
        ax2.plot(idx, ge, color="tab:blue", lw=1.0, alpha=0.6)
        _status_markers(ax2, idx, ge, status)
        g0 = stage.initial_gain_error()
        if g0 is not None and g0 > 0:
            ax2.plot([0], [g0], "o", mfc="white", mec="tab:blue", ms=6, label="initial kernel")
            ax2.plot([0, 1], [g0, ge[0]], color="tab:blue", lw=1.0, alpha=0.6)
        ax2.set_yscale("log")
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        bad = int(np.sum(~np.isfinite(stage.kernel_gain_error)))
        if bad:
            note_box(ax2, "%d update(s) with non-finite gain error not shown" % bad, "top")
    else:
        note_box(ax2, "gain error unavailable (no DARE optimum?)")
    ax2.set_ylabel("‖K − K*‖_F / ‖K*‖_F")
    ax2.set_xlabel("kernel update")
    ax2.set_title("relative gain error", fontsize=10)
    ax2.xaxis.get_major_locator().set_params(integer=True)


# --- (e) closed-loop radius ---------------------------------------------------------------------
def _radius_axes(ax, x, rho, status, line=True):
    rho = np.asarray(rho, dtype=float)
    r = np.where(np.isfinite(rho), rho, np.nan)
    if line:
        ax.plot(x, r, color="tab:blue", lw=1.0, alpha=0.6)
    _status_markers(ax, x, r, status)
    ax.axhline(1.0, color="black", ls="--", lw=1.2, label="ρ = 1 (stability limit)")
    fr = finite(r)
    if fr.size and fr.max() > 10 * max(fr.min(), 1e-300) and fr.min() > 0:
        ax.set_yscale("log")
    ax.set_ylabel("spectral radius ρ(T − B K)")


def plot_radius(run, stage, bounds, path):
    U = stage.n_updates
    fig = new_figure(stage_title(run, stage, "closed-loop spectral radius over the updates"))
    ax = fig.add_subplot(1, 1, 1)
    if U == 0 or stage.kernel_radius is None or len(stage.kernel_radius) != U:
        note_box(ax, "summary level: no per-update radius in this file (record: full or "
                 "decimated keeps it)" if U > 0 and stage.record_level == "summary" else
                 "no kernel update attempted in this stage")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("kernel update")
        return save(fig, path)
    idx = np.arange(1, U + 1)
    _radius_axes(ax, idx, stage.kernel_radius, stage.kernel_status.astype(int))
    final = stage.metric("closed_loop_radius")
    stab = stage.metric("stabilising")
    ax.set_title("true plant under the full gain after each attempt; final ρ = %s (%s)"
                 % ("?" if final is None else "%.4g" % final,
                    "stabilising" if stab else "NOT stabilising"), fontsize=10)
    ax.set_xlabel("kernel update")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.legend(loc="best", fontsize=9)
    return save(fig, path)


# --- (f) identified parameters ------------------------------------------------------------------
def plot_sysid(run, stage, bounds, path):
    t, est, bnd = stage.sysid_t, stage.sysid_estimate, stage.sysid_bound
    if t is None or est is None or len(t) == 0 or est.shape[0] != len(t) or est.size == 0:
        return False
    if bnd is None or bnd.shape != est.shape:
        bnd = np.zeros_like(est)
    T, a, b = est.shape
    flat_e = est.reshape(T, a * b)
    flat_b = np.abs(bnd.reshape(T, a * b))
    fig = new_figure(stage_title(run, stage, "identified parameters: estimate ± bound"))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    # The elements with the widest final bound (at most 10) as estimate ± bound bands.
    order = np.argsort(-np.nan_to_num(flat_b[-1], nan=-1.0))[: min(10, a * b)]
    cmap = plt.get_cmap("tab10")
    for c, k in enumerate(order):
        i, j = divmod(int(k), b)
        col = cmap(c % 10)
        ax1.plot(t, flat_e[:, k], color=col, lw=1.0, label="[%d,%d]" % (i, j))
        ax1.fill_between(t, flat_e[:, k] - flat_b[:, k], flat_e[:, k] + flat_b[:, k], color=col,
                         alpha=0.15, lw=0)
    ax1.set_ylabel("estimate")
    ax1.set_title("%d×%d estimate, the %d entries with the widest final bound (bands: ± bound)"
                  % (a, b, len(order)), fontsize=10)
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="entry")
    mx = np.nanmax(flat_b, axis=1)
    md = np.nanmedian(flat_b, axis=1)
    ax2.plot(t, _safe_log_values(mx), color="tab:red", label="largest bound")
    ax2.plot(t, _safe_log_values(md), color="tab:blue", label="median bound")
    if np.isfinite(_safe_log_values(mx)).any():
        ax2.set_yscale("log")
    ax2.set_ylabel("bound (interval radius)")
    ax2.set_xlabel("time [s]")
    ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    return save(fig, path)


# --- (g) gain heat map --------------------------------------------------------------------------
def _heat(ax, M, rows, cols, norm, vmax, title, sup_rows=0):
    im = ax.imshow(M, cmap="RdBu_r", norm=norm, aspect="auto", interpolation="nearest")
    ax.set_xticks(range(len(cols)))
    ax.set_xticklabels(cols, rotation=45 if len(cols) > 8 else 0, ha="right" if len(cols) > 8
                       else "center", fontsize=8)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels(rows, fontsize=9)
    ax.grid(False)
    if M.size <= 120:
        fs = 8 if M.shape[1] <= 10 else 7
        for i in range(M.shape[0]):
            row = finite(M[i])
            rmax = float(np.max(np.abs(row))) if row.size else 0.0
            for j in range(M.shape[1]):
                v = M[i, j]
                tiny = math.isfinite(v) and v != 0 and abs(v) < 1e-6 * rmax
                txt = (compact(v, 3 if M.shape[1] <= 12 else 2) if not tiny else "≈0") \
                    if math.isfinite(v) else str(v)
                strong = math.isfinite(v) and abs(norm(v) - 0.5) > 0.3
                ax.text(j, i, txt, ha="center", va="center", fontsize=fs,
                        color="white" if strong else ("0.55" if tiny else "black"))
    if sup_rows:
        ax.axhline(M.shape[0] - sup_rows - 0.5, color="black", lw=2.0)
    ax.set_title(title, fontsize=10)
    return im


def plot_gain(run, stage, bounds, path):
    K = stage.final_K
    if K is None or K.size == 0:
        return False
    q = K.shape[1]
    cols = (stage.kernel_names[:q] + ["c%d" % j for j in range(q)])[:q]
    if len(stage.state_names) + len(stage.reference_names) == q:
        cols = stage.state_names + stage.reference_names
    rows = (stage.agent_input_names + ["a%d" % i for i in range(K.shape[0])])[: K.shape[0]]
    M = K
    sup = 0
    S = stage.supervisor_K
    if S is not None and S.ndim == 2 and S.shape[0] > 0 and S.shape[1] == q:
        srows = (stage.supervisor_input_names + ["s%d" % i for i in range(S.shape[0])])
        rows = rows + [n + " *" for n in srows[: S.shape[0]]]
        M = np.vstack([K, S])
        sup = S.shape[0]
    Ks = stage.optimum_K if stage.optimum_K is not None and stage.optimum_K.shape == K.shape \
        and stage.optimum_K.size else None
    vals = finite(M) if Ks is None else np.concatenate([finite(M), finite(Ks)])
    vmax = float(np.max(np.abs(vals))) if vals.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    nz = np.abs(vals[vals != 0])
    if nz.size and vmax / nz.min() > 100:
        norm = SymLogNorm(linthresh=max(vmax * 1e-3, 1e-300), vmin=-vmax, vmax=vmax, base=10)
        scale = "symmetric log colour scale"
    else:
        norm = Normalize(vmin=-vmax, vmax=vmax)
        scale = "linear colour scale"
    fig = new_figure(stage_title(run, stage, "final policy gain K (u = −K [x; r])"))
    if Ks is not None:
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
    else:
        ax1, ax2 = fig.add_subplot(1, 1, 1), None
    title = "final agent gain (final_K)"
    if sup:
        title += "; rows marked * are the supervisor's gain (supervisor/K)"
    im = _heat(ax1, M, rows, cols, norm, vmax, title, sup)
    ax1.set_ylabel("input")
    if ax2 is not None:
        ge = stage.metric("gain_error")
        _heat(ax2, Ks, rows[: Ks.shape[0]], cols, norm, vmax,
              "DARE optimum K* (optimum/K); ‖K − K*‖/‖K*‖ = %s"
              % ("?" if ge is None else "%.3g" % ge))
        ax2.set_ylabel("input")
        ax2.set_xlabel("state / reference")
    else:
        ax1.set_xlabel("state / reference")
        note_box(ax1, "no DARE optimum stored", "top")
    cb = fig.colorbar(im, ax=[a for a in (ax1, ax2) if a is not None], shrink=0.9)
    cb.set_label("gain entry (" + scale + ")")
    return save(fig, path)


# --- run-level: all stages ---------------------------------------------------------------------
def _concat_updates(run, values_of):
    xs, ys, st, seps = [], [], [], []
    offset = 0
    for s in run.stages:
        U = s.n_updates
        v = values_of(s)
        if U and v is not None and len(v) == U:
            xs.append(offset + np.arange(1, U + 1))
            ys.append(np.asarray(v, dtype=float))
            st.append(s.kernel_status.astype(int))
        seps.append((offset, s))
        offset += U
    return xs, ys, st, seps, offset


def _stage_separators(ax, seps, total):
    """Shaded stage regions with their names on top; names of narrow stages (or stages without
    updates) alternate between two rows so they do not overlap."""
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    width_px = ax.get_position().width * FIG_SIZE[0] * FIG_DPI
    labels = []
    for k, (x0, s) in enumerate(seps):
        x1 = seps[k + 1][0] if k + 1 < len(seps) else total
        ax.axvspan(x0 + 0.5, x1 + 0.5, color=colors[k % len(colors)], alpha=0.06, lw=0)
        if k:
            ax.axvline(x0 + 0.5, color="0.3", lw=1.0, ls="--")
        text = "stage %d: %s%s" % (s.index, s.name, "" if x1 > x0 else " (no updates)")
        labels.append(((x0 + x1) / 2 + 0.5, text, (x1 - x0) / max(total, 1) * width_px))
    crowded = any(w < 7.0 * len(t) for _, t, w in labels)
    for k, (x, text, _) in enumerate(labels):
        y = 1.01 + (0.05 if crowded and k % 2 else 0.0)
        ax.text(x, y, text, ha="center", va="bottom", transform=ax.get_xaxis_transform(),
                fontsize=9)


def plot_run_gain_error(run, path):
    xs, ys, st, seps, total = _concat_updates(
        run, lambda s: None if s.kernel_gain_error is None else _safe_log_values(s.kernel_gain_error))
    fig = new_figure("%s · seed %s: relative gain error ‖K − K*‖_F/‖K*‖_F over the kernel updates"
                     % (run.config_name, run.seed))
    ax = fig.add_subplot(1, 1, 1)
    if not xs or not any(np.isfinite(y).any() for y in ys):
        note_box(ax, "no kernel updates with a gain error")
        return save(fig, path)
    for x, y in zip(xs, ys):
        ax.plot(x, y, color="tab:blue", lw=1.2, alpha=0.7)
    _status_markers(ax, np.concatenate(xs), np.concatenate(ys), np.concatenate(st))
    first = True
    for x0, s in seps:  # a stage without updates still has a (transferred) gain and its error
        g = s.metric("gain_error")
        if s.n_updates == 0 and g is not None and math.isfinite(g) and g > 0:
            ax.plot([x0 + 0.5], [g], "D", mfc="none", mec="tab:purple", ms=7, mew=1.5,
                    label="stage without updates: its gain_error" if first else None)
            first = False
    ax.set_yscale("log")
    _stage_separators(ax, seps, total)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(color="0.5", alpha=0.2, label="stage (dashed line: kernel transfer)"))
    ax.legend(handles=handles, loc="best", fontsize=9)
    ax.set_xlim(0.5, total + (1.5 if seps and seps[-1][1].n_updates == 0 else 0.5))
    ax.set_xlabel("kernel update (cumulative over the stages)")
    ax.set_ylabel("‖K − K*‖_F / ‖K*‖_F")
    ax.xaxis.get_major_locator().set_params(integer=True)
    return save(fig, path)


def plot_run_radius(run, path):
    xs, ys, st, seps, total = _concat_updates(run, lambda s: s.kernel_radius)
    fig = new_figure("%s · seed %s: closed-loop spectral radius over the kernel updates"
                     % (run.config_name, run.seed))
    ax = fig.add_subplot(1, 1, 1)
    if not xs:
        note_box(ax, "no kernel updates")
        return save(fig, path)
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    s = np.concatenate(st)
    # Separate line segments per stage.
    for xx, yy in zip(xs, ys):
        ax.plot(xx, np.where(np.isfinite(yy), yy, np.nan), color="tab:blue", lw=1.0, alpha=0.6)
    _radius_axes(ax, x, y, s, line=False)
    first = True
    for x0, st_ in seps:
        r = st_.metric("closed_loop_radius")
        if st_.n_updates == 0 and r is not None and math.isfinite(r):
            ax.plot([x0 + 0.5], [r], "D", mfc="none", mec="tab:purple", ms=7, mew=1.5,
                    label="stage without updates: its closed_loop_radius" if first else None)
            first = False
    _stage_separators(ax, seps, total)
    ax.set_xlim(0.5, total + (1.5 if seps and seps[-1][1].n_updates == 0 else 0.5))
    ax.set_xlabel("kernel update (cumulative over the stages)")
    ax.legend(loc="best", fontsize=9)
    ax.xaxis.get_major_locator().set_params(integer=True)
    return save(fig, path)


# --- registry -----------------------------------------------------------------------------------
def stage_figures(stage):
    """[(key, caption, function)] for a stage; the file is stage<i>-<key>.png."""
    figs = []
    if stage.record_level == "summary":  # no per-step series: the per-update and final figures
        figs.append(("kernel", "relative gain error over the updates (summary level: no "
                     "per-update kernel H)", plot_kernel))
        figs.append(("gain", "final policy gain and the DARE optimum", plot_gain))
        return figs
    quad = is_quadrotor(stage.state_names)
    rotors = stage.input_names and all(n.startswith("Omega") for n in stage.input_names)
    if quad:
        figs.append(("attitude", "attitude angles [deg] with their references (FSS red, SSS "
                     "green where present)",
                     lambda r, s, b, p: plot_states(r, s, b, p, LEVEL, angles=True,
                                                    what="attitude [deg] with references")))
        figs.append(("states", "positions with their references",
                     lambda r, s, b, p: plot_states(r, s, b, p, LEVEL, angles=False,
                                                    what="positions with references")))
    else:
        figs.append(("states", "positions with their references (FSS red, SSS green where "
                     "present)",
                     lambda r, s, b, p: plot_states(r, s, b, p, LEVEL,
                                                    what="positions with references")))
    figs.append(("rates", "velocities / angular rates with tracked rate references",
                 lambda r, s, b, p: plot_states(r, s, b, p, RATE,
                                                what="velocities / rates with references")))
    figs.append(("inputs", ("rotor speeds" if rotors else "inputs") +
                 " with saturation limits", plot_inputs))
    figs.append(("safety", "safety-filter mode", plot_safety))
    figs.append(("kernel", "kernel diagonal and relative gain error over the updates",
                 plot_kernel))
    figs.append(("radius", "closed-loop spectral radius over the updates", plot_radius))
    figs.append(("sysid", "identified-parameter bounds", plot_sysid))
    figs.append(("gain", "final policy gain and the DARE optimum", plot_gain))
    return figs


RUN_FIGURES = [
    ("gain_error", "relative gain error over all kernel updates", plot_run_gain_error),
    ("radius", "closed-loop spectral radius over all kernel updates", plot_run_radius),
]
