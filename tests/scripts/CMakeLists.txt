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

# Docs that cannot rot (tests/scripts/docs_check.py): the marked code blocks of README.md and
# docs/*.md run in a scratch copy of the source tree with the built scl on PATH (```sh run,
# ```python run, ```yaml file=NAME); every relative link, figure and anchor resolves; the config
# reference and the loader's strict key lists agree both ways (and every --set path in the docs
# names loader keys); no machine paths or development-process words in the user-facing files;
# `scl --help` and every subcommand's name an example and `scl run --help` lists every config.
set(docs_check /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs_check.py)
# The examples run about 30 runs of built-in configs (some seconds in Release); like
# result_digest, not in the sanitizer build, whose -O1 Debug binary takes minutes for them.
if(NOT SCL_SANITIZE)
  add_test(NAME docs_examples COMMAND ${docs_check} examples --root ${PROJECT_SOURCE_DIR} --scl $<TARGET_FILE:scl>)
  set_tests_properties(docs_examples PROPERTIES TIMEOUT 300)
endif()
add_test(NAME docs_links COMMAND ${docs_check} links --root ${PROJECT_SOURCE_DIR})
add_test(NAME docs_config_keys COMMAND ${docs_check} config-keys --root ${PROJECT_SOURCE_DIR})
add_test(NAME docs_words COMMAND ${docs_check} words --root ${PROJECT_SOURCE_DIR})
add_test(NAME cli_help COMMAND ${docs_check} help --root ${PROJECT_SOURCE_DIR} --scl $<TARGET_FILE:scl>)
set_tests_properties(docs_links docs_config_keys docs_words cli_help PROPERTIES TIMEOUT 60)
# Record levels (scripts/record-levels-check): every config under configs/ with seed 1
# at --record full, decimated:10 and summary; decimated rows are the full file's every 10th and
# the summary file's metrics and other datasets the full file's, bitwise. About 20 s on 2 cores.
if(NOT SCL_SANITIZE)
  add_test(NAME record_levels COMMAND ${PROJECT_SOURCE_DIR}/scripts/record-levels-check
           --scl $<TARGET_FILE:scl> --jobs 2)
  set_tests_properties(record_levels PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  # Run packs (scripts/pack-check): every config under configs/, seeds 1-2 swept with and without
  # --pack; each packed run equals its single file (scripts/h5compare), unpack --verify passes,
  # load_sweep joins the same rows. About 20 s on 2 cores.
  add_test(NAME pack_check COMMAND ${PROJECT_SOURCE_DIR}/scripts/pack-check --scl $<TARGET_FILE:scl> --jobs 2)
  set_tests_properties(pack_check PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
