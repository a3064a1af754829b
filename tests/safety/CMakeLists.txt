scl_add_test(safety SOURCES sherpa_test.cpp LIBS scl::safety)
