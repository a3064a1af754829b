scl_add_test(config SOURCES loader_test.cpp bad_configs_test.cpp LIBS scl::config)
