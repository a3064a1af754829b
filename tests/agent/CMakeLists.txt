scl_add_test(agent SOURCES q_learner_test.cpp lqt_task_test.cpp LIBS scl::agent)
