"""Plotting helpers for scl results (scripts/plot, scripts/plot-sweep).

Figures are made from the HDF5 file (or summary.csv) alone; matplotlib runs on the Agg backend.
Every figure is FIG_SIZE inches at FIG_DPI (1000 x 600 pixels by default), saved without
tight bounding boxes so the pixel size is exact.
"""

import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
# The result reader is the shared package python/scl_results (docs/results.md, "Reading results in Python").
sys.path.insert(0, os.path.join(os.path.dirname(os.path.realpath(__file__)), "..", "..", "python"))

import matplotlib  # noqa: E402

matplotlib.use("Agg")

FIG_SIZE = (10.0, 6.0)
FIG_DPI = 100

matplotlib.rcParams.update(
    {
        "font.size": 10,
        "axes.titlesize": 11,
        "axes.labelsize": 10,
        "legend.fontsize": 9,
        "xtick.labelsize": 9,
        "ytick.labelsize": 9,
        "figure.titlesize": 12,
        "axes.grid": True,
        "grid.alpha": 0.3,
        "lines.linewidth": 1.2,
        "savefig.dpi": FIG_DPI,
        "figure.dpi": FIG_DPI,
        "axes.formatter.useoffset": False,
    }
)
