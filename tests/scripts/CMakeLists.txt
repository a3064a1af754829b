# scripts/plot and scripts/plot-sweep end to end (needs /usr/bin/python3 with numpy, h5py and
# matplotlib; the test reports "skipped" without them).
add_test(NAME plots COMMAND ${PROJECT_SOURCE_DIR}/tests/scripts/plot_test.sh $<TARGET_FILE:scl>)
set_tests_properties(plots PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# `scl sweep --emit-slurm` on a real single-node Slurm (scripts/slurm-test): installs Debian's
# slurm-wlm and munge if missing, starts munged, slurmctld and slurmd in a temporary directory,
# runs a sweep as a job array plus a merge job and compares it with the same sweep run locally.
# About 30 s; runs alone (it starts daemons); skipped (77) where Slurm cannot be installed or
# started. `ctest -LE slurm` (or scripts/test --no-slurm) leaves it out.
add_test(NAME slurm COMMAND ${PROJECT_SOURCE_DIR}/scripts/slurm-test --scl $<TARGET_FILE:scl>)
set_tests_properties(slurm PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 1200 LABELS slurm)

# Bitwise reproducibility (scripts/result-digest): every config under configs/ with seeds 1-3,
# every dataset and attribute of the result files (wall_seconds and scl_version aside) against
# the digests in tests/data/result-digests.txt. About 15 s on 2 cores. Regenerate the reference
# after a change that alters results on purpose: scripts/result-digest --out
# tests/data/result-digests.txt. Not in the sanitizer build, whose -O1 Debug binary takes
# several minutes for the 27 runs; the reference is of the Release build's results.
if(NOT SCL_SANITIZE)
  add_test(NAME result_digest COMMAND ${PROJECT_SOURCE_DIR}/scripts/result-digest
           --scl $<TARGET_FILE:scl> --check --jobs 2)
  set_tests_properties(result_digest PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()

# python/scl_results (load_run, load_sweep) against results the test writes with the built scl.
add_test(NAME python_reader COMMAND /usr/bin/python3 -m unittest discover -s ${PROJECT_SOURCE_DIR}/tests/python -v)
set_tests_properties(python_reader PROPERTIES TIMEOUT 120
  ENVIRONMENT "SCL_BINARY=$<TARGET_FILE:scl>;MPLBACKEND=Agg")

# docs/notebooks/explore.ipynb executed headless (jupyter nbconvert, Debian's python3 kernel); a
# cell that raises fails the test.
add_test(NAME notebook COMMAND ${PROJECT_SOURCE_DIR}/tests/scripts/notebook_test.sh $<TARGET_FILE:scl>)
set_tests_properties(notebook PROPERTIES TIMEOUT 180)

# Record levels (issue 25, scripts/record-levels-check): every config under configs/ with seed 1
# at --record full, decimated:10 and summary; decimated rows are the full file's every 10th and
# the summary file's metrics and other datasets the full file's, bitwise. About 20 s on 2 cores.
if(NOT SCL_SANITIZE)
  add_test(NAME record_levels COMMAND ${PROJECT_SOURCE_DIR}/scripts/record-levels-check
           --scl $<TARGET_FILE:scl> --jobs 2)
  set_tests_properties(record_levels PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
