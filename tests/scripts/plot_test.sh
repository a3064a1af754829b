#!/usr/bin/env bash
# End-to-end test of scripts/plot and scripts/plot-sweep (issue 6).
#   tests/scripts/plot_test.sh path/to/scl
# Makes short results with the scl binary (curriculum, quadrotor, a curriculum with a supervisor,
# a file with synthetic SSS/sysid data, two 3-run sweeps), runs both scripts and checks that every
# expected PNG exists, is a valid PNG of 1000x600 pixels and not trivially small, and that each
# index.html shows exactly the figures on disk. Exit 0 = pass, 77 = skipped (no Debian python
# with numpy/h5py/matplotlib), anything else = failure.
set -euo pipefail

scl="${1:?usage: plot_test.sh path/to/scl}"
root="$(cd "$(dirname "$0")/../.." && pwd)"
py=/usr/bin/python3
plot="$root/scripts/plot"
plot_sweep="$root/scripts/plot-sweep"

if ! "$py" -c 'import numpy, h5py, matplotlib' 2>/dev/null; then
  echo "plot_test: SKIP: $py lacks numpy/h5py/matplotlib" >&2
  exit 77
fi
[ -x "$scl" ] || { echo "plot_test: $scl is not executable" >&2; exit 1; }
[ -x "$plot" ] && [ -x "$plot_sweep" ] || { echo "plot_test: scripts not executable" >&2; exit 1; }

tmp="$(mktemp -d "${TMPDIR:-/tmp}/plot_test.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
export MPLCONFIGDIR="$tmp/mpl"  # no writes to $HOME, no font-cache races between tests
fail=0
die() { echo "plot_test: FAIL: $*" >&2; fail=1; }

msd="$root/configs/msd/curriculum.yaml"
short=(--set 'stages[0].duration=5' --set 'stages[1].duration=5' --set 'stages[2].duration=5')

# --- results -------------------------------------------------------------------------------
"$scl" -q run "$msd" "${short[@]}" --out "$tmp/cur.h5"
"$scl" -q run "$root/configs/quadrotor/flat.yaml" --set 'stages[0].duration=5' --out "$tmp/quad.h5"
# Stage 1 with a supervisor on m2.f (supervisor rows in the gain heat map, u_a ≠ u).
"$scl" -q run "$msd" "${short[@]}" --set 'stages[1].agent.inputs=[m3.f]' \
  --set 'stages[1].supervisor={type: lqr, Q: [1, 1, 1, 1], R: [1, 1]}' --out "$tmp/sup.h5"
"$scl" -q sweep "$msd" --runs 3 --jobs 2 "${short[@]}" --out "$tmp/msd_sweep" >/dev/null
"$scl" -q sweep "$root/configs/msd/flat_offline.yaml" --runs 3 --jobs 2 \
  --set 'stages[0].duration=2' --out "$tmp/offline_sweep" >/dev/null

# Placeholders (safety/sss_*, sysid/*) filled with synthetic data, and a safety mode that is
# not all -1, so the SSS shading and the sysid figure are drawn too.
cp "$tmp/cur.h5" "$tmp/synthetic.h5"
"$py" - "$tmp/synthetic.h5" <<'EOF'
import sys
import h5py
import numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    g = f["stages/2"]
    x = g["x"][:, 2]  # m3.x, the fatal-bound state
    n = len(x)
    for name, v in (("sss_lower", np.minimum.accumulate(x) - 0.1),
                    ("sss_upper", np.maximum.accumulate(x) + 0.1)):
        del g["safety/" + name]
        g["safety"].create_dataset(name, data=v[:, None])
    del g["safety/mode"]
    g["safety"].create_dataset("mode", data=((np.arange(n) // 50) % 3 - 1).astype(np.int8))
    t = np.linspace(0.0, 5.0, 20)
    est = np.ones((20, 6, 9)) * np.arange(54).reshape(1, 6, 9) / 54.0
    bnd = np.exp(-t)[:, None, None] * np.ones((1, 6, 9))
    for name, v in (("t", t), ("estimate", est), ("bound", bnd)):
        del g["sysid/" + name]
        g["sysid"].create_dataset(name, data=v)
EOF

# --- plots (in parallel; each job's exit status is checked) ---------------------------------
pids=() what=()
bg() { "$@" >"$tmp/log.${#pids[@]}" 2>&1 & pids+=($!); what+=("$*"); }
bg "$plot" -q "$tmp/cur.h5"   # default directory: cur-plots/
bg "$plot" -q "$tmp/quad.h5" -o "$tmp/quad_plots"
bg "$plot" -q "$tmp/sup.h5" -o "$tmp/sup_plots" \
  --only stage1-states,stage1-inputs,stage1-kernel,stage1-gain
bg "$plot" -q "$tmp/synthetic.h5" -o "$tmp/synthetic_plots" \
  --only stage2-states,stage2-safety,stage2-sysid --no-index
bg "$plot_sweep" -q "$tmp/msd_sweep/summary.csv" "$tmp/offline_sweep/summary.csv" \
  -o "$tmp/sweep_plots"
for i in "${!pids[@]}"; do
  if ! wait "${pids[$i]}"; then
    die "${what[$i]} failed:"
    cat "$tmp/log.$i" >&2
  fi
done

msd_stage="states rates inputs safety kernel radius gain"
quad_stage="attitude states rates inputs safety kernel radius gain"
expect() {  # dir, then the PNG names expected there
  local dir="$1"; shift
  printf '%s\n' "$@" >"$dir.expected"
}
names() {  # names(list, stages...): stage<s>-<f>.png for every stage s and figure f in list
  local list="$1"; shift
  for s in "$@"; do for f in $list; do echo "stage$s-$f.png"; done; done
}
expect "$tmp/cur-plots" gain_error.png radius.png $(names "$msd_stage" 0 1 2)
expect "$tmp/quad_plots" gain_error.png radius.png $(names "$quad_stage" 0)
expect "$tmp/sup_plots" $(names "states inputs kernel gain" 1)
expect "$tmp/synthetic_plots" $(names "states safety sysid" 2)
expect "$tmp/sweep_plots" rates.png gain_error.png tracking_rmse.png wall_seconds.png

# --- checks --------------------------------------------------------------------------------
"$py" - "$tmp" "$root" <<'EOF' || fail=1
import os, re, struct, sys
tmp, root = sys.argv[1], sys.argv[2]
W, H, MIN_BYTES = 1000, 600, 8000
bad = []
for d in ("cur-plots", "quad_plots", "sup_plots", "synthetic_plots", "sweep_plots"):
    path = os.path.join(tmp, d)
    expected = open(path + ".expected").read().split()
    if not os.path.isdir(path):
        bad.append("%s: directory missing" % d)
        continue
    present = sorted(f for f in os.listdir(path) if f.endswith(".png"))
    for f in expected:
        p = os.path.join(path, f)
        if not os.path.isfile(p):
            bad.append("%s/%s: missing" % (d, f))
            continue
        data = open(p, "rb").read(33)
        size = os.path.getsize(p)
        if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
            bad.append("%s/%s: not a PNG" % (d, f))
            continue
        w, h = struct.unpack(">II", data[16:24])
        if (w, h) != (W, H):
            bad.append("%s/%s: %dx%d pixels, expected %dx%d" % (d, f, w, h, W, H))
        if size < MIN_BYTES:
            bad.append("%s/%s: only %d bytes" % (d, f, size))
    extra = sorted(set(present) - set(expected))
    if extra:
        bad.append("%s: unexpected figures %s" % (d, ", ".join(extra)))
    index = os.path.join(path, "index.html")
    if d == "synthetic_plots":
        if os.path.exists(index):
            bad.append("synthetic_plots: index.html written despite --no-index")
        continue
    if not os.path.isfile(index) or os.path.getsize(index) < 500:
        bad.append("%s/index.html: missing or empty" % d)
        continue
    html = open(index, encoding="utf-8").read()
    srcs = re.findall(r'<img src="([^"]+)"', html)
    for s in srcs:
        if not os.path.isfile(os.path.join(path, s)):
            bad.append("%s/index.html: image %s does not exist" % (d, s))
    missing = sorted(set(expected) - set(srcs))
    if missing:
        bad.append("%s/index.html: does not show %s" % (d, ", ".join(missing)))
    if d != "sweep_plots":
        for word in ("scl_version", "stabilising", "gain_error", "closed_loop_radius",
                     "fss_entries", "tracking_rmse", "wall_seconds", "updates accepted",
                     "updates rejected", "note", "complete", "seed"):
            if word not in html:
                bad.append("%s/index.html: summary table lacks %r" % (d, word))
    else:
        for word in ("msd_sweep", "offline_sweep", "95 % CI", "stabilising"):
            if word not in html:
                bad.append("sweep_plots/index.html: lacks %r" % word)

# The config extraction must give the same bounds with PyYAML and with the fallback parser.
sys.path.insert(0, os.path.join(root, "scripts"))
from plotlib.sweep import wilson  # noqa: E402  (plotlib puts python/ on sys.path)
from scl_results.config import stage_bounds  # noqa: E402
from scl_results.run import Run  # noqa: E402
for name in ("cur.h5", "quad.h5"):
    text = Run(os.path.join(tmp, name)).config_yaml
    fallback = stage_bounds(text, use_yaml=False)
    if not fallback or not any(b.fatal for b in fallback):
        bad.append("fallback config parser found no fatal bounds in " + name)
    try:
        import yaml  # noqa: F401
    except ImportError:
        continue
    if repr(stage_bounds(text)) != repr(fallback):
        bad.append("PyYAML and fallback config bounds differ for " + name)

# Wilson interval reference values (k=10, n=20: [0.2993, 0.7007]; k=n=20: [0.8389, 1]).
for (k, n), ref in (((10, 20), (0.2993, 0.7007)), ((20, 20), (0.8389, 1.0)),
                    ((0, 20), (0.0, 0.1611))):
    got = wilson(k, n)
    if any(abs(a - b) > 1e-4 for a, b in zip(got, ref)):
        bad.append("wilson(%d, %d) = %r, expected %r" % (k, n, got, ref))

for b in bad:
    print("plot_test: FAIL: " + b, file=sys.stderr)
sys.exit(1 if bad else 0)
EOF

if [ "$fail" -ne 0 ]; then
  echo "plot_test: FAILED" >&2
  exit 1
fi
echo "plot_test: OK"
