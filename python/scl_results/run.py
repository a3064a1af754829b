"""Reading an scl result file (docs/results.md, "HDF5 layout"): numpy arrays on `Stage`,
and pandas DataFrames with named columns (`Stage.states`, `.inputs`, `.references`, `.kernel`,
`Run.metrics`). pandas is imported only by the DataFrame accessors."""

import math
import re

import h5py
import numpy as np

# agent::UpdateStatus (lib/agent/q_learner.hpp): the legend files write on kernel/status (used
# for files written before it).
UPDATE_STATUS = {
    0: "collecting",
    1: "accepted",
    2: "rank_deficient",
    3: "ill_conditioned",
    4: "non_finite",
    5: "singular_H_uu",
    6: "indefinite_H_uu",
}

# Safety-filter modes (docs/results.md, HDF5 layout: safety/mode).
SAFETY_MODES = {-1: "inactive", 0: "approve", 1: "suggest", 2: "backup", 3: "last resort"}


def _text(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray) and v.shape == ():
        return _text(v[()])
    return str(v)


def _names(v):
    if v is None:
        return []
    if isinstance(v, (str, bytes)):
        return [_text(v)] if _text(v) else []
    return [_text(x) for x in np.asarray(v).ravel()]


def _scalar(v, default=None):
    if v is None:
        return default
    a = np.asarray(v)
    if a.size != 1:
        return default
    x = a.ravel()[0]
    if isinstance(x, (bytes, str)):
        return _text(x)
    return x.item() if hasattr(x, "item") else x


def _dataset(group, path, ndim=None):
    """The dataset as a float/int array, or None if missing. ndim pads empty shapes."""
    if path not in group:
        return None
    d = group[path]
    if not isinstance(d, h5py.Dataset):
        return None
    a = d[()]
    a = np.asarray(a)
    if ndim is not None and a.ndim != ndim:
        if a.size == 0:
            a = a.reshape((0,) * ndim)
        else:
            return None
    return a


class Stage:
    """One /stages/<i> group."""

    def __init__(self, index, g):
        self.index = index
        at = g.attrs
        self.attrs = {k: at[k] for k in at.keys()}
        self.name = _text(at.get("name", "stage%d" % index))
        self.state_names = _names(at.get("state_names"))
        self.input_names = _names(at.get("input_names"))
        self.reference_names = _names(at.get("reference_names"))
        self.agent_input_names = _names(at.get("agent_input_names"))
        self.kernel_names = _names(at.get("kernel_names"))
        self.tracking_names = _names(at.get("tracking_names"))
        self.supervisor_input_names = _names(at.get("supervisor_input_names"))
        self.dt = float(_scalar(at.get("dt"), float("nan")))
        # What the file keeps of the stage (docs/config-reference.md, `record`); files written
        # before record levels are full.
        self.record_level = _text(at.get("record_level", "full"))
        self.record_every = int(_scalar(at.get("record_every"), 1))
        self.note = _text(at.get("note", ""))
        self.transfer_note = ""
        if "transfer" in g:
            self.transfer_note = _text(g["transfer"].attrs.get("note", ""))

        self.t = _dataset(g, "t", 1)
        self.episode = _dataset(g, "episode", 1)
        self.x = _dataset(g, "x", 2)
        self.x_meas = _dataset(g, "x_meas", 2)
        self.r = _dataset(g, "r", 2)
        self.u = _dataset(g, "u", 2)
        self.u_agent = _dataset(g, "u_agent", 2)
        self.cost = _dataset(g, "cost", 1)
        self.kernel_t = _dataset(g, "kernel/t", 1)
        self.kernel_status = _dataset(g, "kernel/status", 1)
        self.kernel_H = _dataset(g, "kernel/H", 3)
        self.kernel_K = _dataset(g, "kernel/K", 3)
        self.kernel_gain_error = _dataset(g, "kernel/gain_error", 1)
        self.kernel_radius = _dataset(g, "kernel/closed_loop_radius", 1)
        self._kernel_condition = _dataset(g, "kernel/condition", 1)
        self.initial_H = _dataset(g, "initial_H", 2)
        self.final_H = _dataset(g, "final_H", 2)
        self.final_K = _dataset(g, "final_K", 2)
        self.optimum_H = _dataset(g, "optimum/H", 2)
        self.optimum_K = _dataset(g, "optimum/K", 2)
        self.supervisor_K = _dataset(g, "supervisor/K", 2)
        self.tracking_rmse_per_signal = _dataset(g, "metrics/tracking_rmse", 1)
        self.safety_mode = _dataset(g, "safety/mode", 1)
        self.sss_lower = _dataset(g, "safety/sss_lower", 2)
        self.sss_upper = _dataset(g, "safety/sss_upper", 2)
        self.sysid_t = _dataset(g, "sysid/t", 1)
        self.sysid_estimate = _dataset(g, "sysid/estimate", 3)
        self.sysid_bound = _dataset(g, "sysid/bound", 3)
        # The identifier's last model (decimated and summary files), [vec(A) vec(B) vec(F)].
        self.sysid_final_estimate = _dataset(g, "sysid/final_estimate", 1)
        self.sysid_final_bound = _dataset(g, "sysid/final_bound", 1)
        # Units stored on the datasets (attribute `units`, one per column) by scl >= 0.1 with
        # self-describing files; older files get them from the names (units.py).
        self._stored_units = {}
        for key in ("x", "x_meas", "r", "u", "u_agent"):
            if key in g and "units" in g[key].attrs:
                self._stored_units[key] = _names(g[key].attrs["units"])
        self.status_legend = dict(UPDATE_STATUS)
        if "kernel/status" in g and "legend" in g["kernel/status"].attrs:
            self.status_legend = dict(enumerate(_names(g["kernel/status"].attrs["legend"])))

        n = len(self.state_names)
        if self.x is not None and self.x.shape[1] != n:
            self.state_names = (self.state_names + ["x%d" % j for j in range(self.x.shape[1])])[
                : self.x.shape[1]
            ]
        if self.u is not None and self.u.shape[1] != len(self.input_names):
            self.input_names = (self.input_names + ["u%d" % j for j in range(self.u.shape[1])])[
                : self.u.shape[1]
            ]
        if self.r is not None and self.r.shape[1] != len(self.reference_names):
            self.reference_names = (
                self.reference_names + ["r%d" % j for j in range(self.r.shape[1])]
            )[: self.r.shape[1]]

        self.time = continuous_time(self.t, self.episode, self.dt)
        self.episode_starts = episode_starts(self.time, self.episode)

    # --- metrics -------------------------------------------------------------------------------
    def metric(self, key, default=None):
        return _scalar(self.attrs.get(key), default)

    @property
    def steps(self):
        s = self.metric("steps")
        if s is None and self.t is not None:
            s = len(self.t)
        return s

    @property
    def n_updates(self):
        return 0 if self.kernel_status is None else len(self.kernel_status)

    @property
    def accepted(self):
        if self.kernel_status is None:
            return np.zeros(0, dtype=bool)
        return self.kernel_status == 1

    def has_time_series(self):
        return self.time is not None and len(self.time) > 0

    @property
    def step_of_row(self):
        """Step index of each row of the per-step series: 0, 1, … (full), 0, N, 2N, …
        (decimated every N), or None (summary: no per-step series)."""
        if self.record_level == "summary":
            return None
        rows = 0 if self.t is None else len(self.t)
        return np.arange(rows, dtype=np.int64) * (self.record_every if self.record_level ==
                                                  "decimated" else 1)

    def require_series(self, what):
        """Raises ValueError if this stage's file keeps no per-step series (summary level)."""
        if self.record_level == "summary":
            raise ValueError(
                "stage %d (%s) was recorded at the summary level: it has no per-step series (%s); "
                "rerun the seed with `scl run --record full` (or decimated:N) for them"
                % (self.index, self.name, what))

    # --- signals -------------------------------------------------------------------------------
    def tracking_pairs(self):
        """[(state, reference)] from tracking_names ("state-reference"), split against the
        known names (names may contain '-' themselves)."""
        out = []
        for tn in self.tracking_names:
            pair = None
            for s in self.state_names:
                if tn.startswith(s + "-") and tn[len(s) + 1 :] in self.reference_names:
                    pair = (s, tn[len(s) + 1 :])
                    break
            if pair is None and "-" in tn:
                a, b = tn.split("-", 1)
                pair = (a, b)
            if pair is not None:
                out.append(pair)
        return out

    def reference_of(self, state):
        for s, r in self.tracking_pairs():
            if s == state and r in self.reference_names:
                return r
        return None

    def state_column(self, name):
        return self.state_names.index(name) if name in self.state_names else None

    def reference_column(self, name):
        return self.reference_names.index(name) if name in self.reference_names else None

    def initial_gain_error(self):
        """‖K0 − K*‖_F/‖K*‖_F of the gain of initial_H (K = H_uu⁻¹ H_ux), or None."""
        H, Ks = self.initial_H, self.optimum_K
        if H is None or Ks is None or Ks.size == 0:
            return None
        q = Ks.shape[1]
        if H.shape[0] <= q:
            return None
        try:
            K0 = np.linalg.solve(H[q:, q:], H[q:, :q])
        except np.linalg.LinAlgError:
            return None
        if K0.shape != Ks.shape:
            return None
        nk = np.linalg.norm(Ks)
        return float(np.linalg.norm(K0 - Ks) / nk) if nk > 0 else None


    # --- pandas views --------------------------------------------------------------------------
    _SERIES = {"x": "state_names", "x_meas": "state_names", "r": "reference_names",
               "u": "input_names", "u_agent": "input_names"}

    def columns(self, key):
        """Column names of the time series `key` (x, x_meas, r, u, u_agent)."""
        names = list(getattr(self, self._SERIES[key]))
        a = getattr(self, key)
        width = 0 if a is None else a.shape[1]
        if len(names) != width:  # u_agent of a stage without agent input names, say
            names = (names + ["%s%d" % (key, j) for j in range(width)])[:width]
        return names

    def units_of(self, key):
        """{column: unit} of the time series `key`, in stored (SI) units; "" where unknown."""
        cols = self.columns(key)
        stored = self._stored_units.get(key)
        if stored is not None and len(stored) == len(cols):
            return dict(zip(cols, stored))
        from .units import input_unit, reference_unit, state_unit, stored_unit

        if key in ("x", "x_meas"):
            return {c: stored_unit(state_unit(c, self.state_names)) for c in cols}
        if key == "r":
            return {c: stored_unit(reference_unit(c, self)) for c in cols}
        return {c: stored_unit(input_unit(c)) for c in cols}

    def frame(self, key):
        """The time series `key` as a DataFrame indexed by continuous time `t` [s], one column per
        signal; `df.attrs["units"]` maps columns to units."""
        import pandas as pd

        self.require_series(key)
        a = getattr(self, key)
        cols = self.columns(key)
        if a is None:
            a = np.zeros((0, len(cols)))
        time = self.time if self.time is not None else np.arange(len(a), dtype=float)
        df = pd.DataFrame(a, columns=cols, index=pd.Index(time[: len(a)], name="t"))
        df.attrs["units"] = self.units_of(key)
        return df

    @property
    def states(self):
        """True plant state x (DataFrame)."""
        return self.frame("x")

    @property
    def measured_states(self):
        """Measured state x_meas = x + noise (DataFrame)."""
        return self.frame("x_meas")

    @property
    def references(self):
        """Reference oscillator state r (DataFrame)."""
        return self.frame("r")

    @property
    def inputs(self):
        """Applied (saturated, filtered) plant input u (DataFrame)."""
        return self.frame("u")

    @property
    def agent_inputs(self):
        """Proposed input u_agent (agent and supervisor rows with excitation, before saturation
        and the safety filter; one column per plant input) (DataFrame)."""
        return self.frame("u_agent")

    @property
    def signals(self):
        """Everything per step in one DataFrame: episode, x, x_meas (columns "<name> (meas)"), r,
        u, u_agent ("<name> (agent)"), cost, safety_mode."""
        import pandas as pd

        self.require_series("signals")
        parts = [self.states, self.measured_states.add_suffix(" (meas)"), self.references,
                 self.inputs, self.agent_inputs.add_suffix(" (agent)")]
        df = pd.concat(parts, axis=1)
        n = len(df)
        for name, a in (("episode", self.episode), ("cost", self.cost),
                        ("safety_mode", self.safety_mode)):
            if a is not None and len(a) >= n:
                df[name] = a[:n]
        units = {}
        for p in parts:
            units.update(p.attrs["units"])
        df.attrs["units"] = units
        return df

    @property
    def kernel(self):
        """One row per attempted kernel update: t, status (int), status_name, accepted,
        condition, gain_error, closed_loop_radius (at every record level). The matrices are
        `kernel_H`, `kernel_K` (U x d x d, U x m_a x (n+p)) in the same order; None at the
        summary level."""
        import pandas as pd

        n = self.n_updates
        df = pd.DataFrame({"t": self.kernel_t if self.kernel_t is not None else np.zeros(n)})
        df["status"] = self.kernel_status if self.kernel_status is not None else np.zeros(n, int)
        df["status_name"] = [self.status_legend.get(int(v), str(int(v))) for v in df["status"]]
        df["accepted"] = df["status"] == 1
        for name, a in (("condition", self._kernel_condition), ("gain_error",
                        self.kernel_gain_error), ("closed_loop_radius", self.kernel_radius)):
            df[name] = a if a is not None and len(a) == n else np.nan
        df.index.name = "update"
        return df

    @property
    def metrics(self):
        """The stage's metric attributes as a dict (bools as 0/1, as stored)."""
        skip = set(self._NAME_ATTRS) | {"name"}
        return {k: (_text(v) if k == "note" else _scalar(v)) for k, v in self.attrs.items()
                if k not in skip}

    _NAME_ATTRS = ("state_names", "input_names", "reference_names", "agent_input_names",
                   "kernel_names", "tracking_names", "supervisor_input_names")

    def fatal_bounds(self, config_yaml):
        """{state: (lower, upper)} of the stage's fatal bounds (FSS) from the resolved config."""
        from .config import stage_bounds

        bounds = stage_bounds(config_yaml)
        if self.index < len(bounds):
            return dict(bounds[self.index].fatal)
        return {}


class Run:
    def __init__(self, path, file=None):
        """`path` names the run (a file, or 'pack.h5#seed'); `file`, if given, is what h5py
        opens instead of `path` (a file-like object: a packed run's bytes)."""
        self.path = path
        with h5py.File(path if file is None else file, "r") as f:
            at = f.attrs
            self.attrs = {k: at[k] for k in at.keys()}
            self.config_yaml = _text(at.get("config", ""))
            self.config_name = _text(at.get("config_name", "")) or _config_name(self.config_yaml)
            self.seed = _scalar(at.get("seed"))
            self.scl_version = _text(at.get("scl_version", "?"))
            c = _scalar(at.get("complete"))
            self.complete = None if c is None else bool(c)
            self.stage_count = _scalar(at.get("stage_count"))
            self.stages = []
            if "stages" in f:
                keys = [k for k in f["stages"].keys() if re.fullmatch(r"\d+", k)]
                for k in sorted(keys, key=int):
                    self.stages.append(Stage(int(k), f["stages"][k]))

    def stage(self, which):
        """A stage by index or name."""
        if isinstance(which, str):
            for s in self.stages:
                if s.name == which:
                    return s
            raise KeyError("%s: no stage named %r (stages: %s)" % (
                self.path, which, ", ".join(s.name for s in self.stages)))
        return self.stages[which]

    def __getitem__(self, which):
        return self.stage(which)

    def __len__(self):
        return len(self.stages)

    @property
    def metrics(self):
        """One row per stage (index `stage`): name and every metric attribute."""
        import pandas as pd

        rows = [dict(stage=s.index, name=s.name, **s.metrics) for s in self.stages]
        return pd.DataFrame(rows).set_index("stage") if rows else pd.DataFrame()

    def fatal_bounds(self, stage):
        """{state: (lower, upper)} of stage `stage` (index or name), from the resolved config."""
        return self.stage(stage).fatal_bounds(self.config_yaml)

    def __repr__(self):
        return "Run(%r: %s seed %s, %d stages%s)" % (
            self.path, self.config_name, self.seed, len(self.stages),
            "" if self.complete is not False else ", incomplete")


def load_run(path, seed=None):
    """Reads one scl result file (HDF5), or the run of `seed` in a run pack (`scl sweep
    --pack`; also written 'dir/name-pack.h5#7'). Raises OSError if it cannot be opened, KeyError
    for a seed the pack lacks, ValueError for a pack without a seed or a damaged packed run."""
    from .pack import Pack, is_pack, split_seed

    if seed is None:
        path, seed = split_seed(path)
    if seed is not None or is_pack(path):
        if seed is None:
            raise ValueError("%s is a run pack: give the seed (load_run(path, seed=N) or '%s#N')"
                             % (path, path))
        return Pack(path).run(seed)
    return Run(path)


def _config_name(yaml_text):
    m = re.search(r"^name:\s*(.+?)\s*$", yaml_text or "", re.M)
    return m.group(1).strip("\"'") if m else "?"


def continuous_time(t, episode, dt):
    """Time within the episode made continuous across episodes (episode k starts where k−1
    ended, one dt later)."""
    if t is None:
        return None
    t = np.asarray(t, dtype=float)
    if episode is None or len(episode) != len(t) or len(t) == 0:
        return t
    out = t.copy()
    offset = 0.0
    step = dt if (dt and math.isfinite(dt)) else 0.0
    for e in np.unique(episode):
        idx = np.nonzero(episode == e)[0]
        out[idx] = t[idx] + offset
        offset = out[idx[-1]] + step
    return out


def episode_starts(time, episode):
    """Times at which episodes 1, 2, … start (for vertical separators)."""
    if time is None or episode is None or len(episode) != len(time) or len(time) < 2:
        return []
    change = np.nonzero(np.diff(episode) != 0)[0] + 1
    return [float(time[i]) for i in change]
