scl_add_test(curriculum SOURCES kernel_transfer_test.cpp LIBS scl::curriculum scl::experiment)
