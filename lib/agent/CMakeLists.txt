add_library(scl_agent lqt_task.cpp q_learner.cpp)
add_library(scl::agent ALIAS scl_agent)
target_link_libraries(scl_agent PUBLIC scl::plant scl::signal scl::linalg)
