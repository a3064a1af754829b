scl_add_test(linalg SOURCES dare_test.cpp small_product_test.cpp zoh_test.cpp LIBS scl::linalg)
