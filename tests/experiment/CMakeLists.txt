scl_add_test(experiment LONG SOURCES stage_runner_test.cpp LIBS scl::experiment)
