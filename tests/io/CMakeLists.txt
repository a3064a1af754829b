scl_add_test(io SOURCES hdf5_writer_test.cpp summary_table_test.cpp integrity_test.cpp sha256_test.cpp
  run_pack_test.cpp LIBS scl::io scl::hdf5)
# A regression of the global-heap check would hang inside libhdf5 rather than fail.
set_tests_properties(io PROPERTIES TIMEOUT 300)
