# scripts/plot and scripts/plot-sweep end to end (needs /usr/bin/python3 with numpy, h5py and
# matplotlib; the test reports "skipped" without them).
add_test(NAME plots COMMAND ${PROJECT_SOURCE_DIR}/tests/scripts/plot_test.sh $<TARGET_FILE:scl>)
set_tests_properties(plots PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
