add_library(scl_safety safe_set.cpp sherpa.cpp)
add_library(scl::safety ALIAS scl_safety)
target_link_libraries(scl_safety PUBLIC scl::interval scl::common)
