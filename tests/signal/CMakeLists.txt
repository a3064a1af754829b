scl_add_test(signal SOURCES signal_test.cpp LIBS scl::signal)
