"""Reading scl results in Python: one run's HDF5 file and a sweep's summary.csv.

    import scl_results as sr
    run = sr.load_run("result.h5")       # Run: .stages, .metrics (DataFrame), .config_yaml
    run = sr.load_run("sweep/safe_curriculum-pack.h5", seed=7)   # a run of a run pack
    st = run["stage3"]                   # or run[2]: Stage
    st.states, st.references, st.inputs  # DataFrames indexed by time t [s], named columns
    st.states.attrs["units"]             # {"m1.x": "m", ...}
    st.kernel                            # one row per attempted kernel update
    df = sr.load_sweep("sweep_dir")      # summary.csv joined with each run file's metadata
    sr.rates(df)                         # stabilising rate with 95 % Wilson interval per stage
    sr.certified_share(df)               # the safety filter's certified share, as scl stats

Needs numpy and h5py, and pandas for the DataFrames (Debian: python3-numpy, python3-h5py,
python3-pandas; see scripts/install-deps). Put the repository's python/ directory on sys.path.
"""

from .pack import Pack, is_pack, open_pack  # noqa: F401
from .run import SAFETY_MODES, UPDATE_STATUS, Run, Stage, load_run  # noqa: F401
from .sweep import (FILTER_MODES, Z95, certified_share, load_sweep, rates,  # noqa: F401
                    read_summary, wilson)
