scl_add_test(experiment LONG SOURCES stage_runner_test.cpp environment_test.cpp
              learning_agent_test.cpp model_handoff_test.cpp model_prior_test.cpp recorder_test.cpp
              noisy_learning_test.cpp initial_policy_test.cpp generated_learning_test.cpp
              record_levels_test.cpp record_stream_test.cpp LIBS scl::experiment scl::config scl::io)
