scl_add_test(interval SOURCES propagation_test.cpp LIBS scl::interval)
