add_library(scl_signal reference.cpp excitation.cpp)
add_library(scl::signal ALIAS scl_signal)
target_link_libraries(scl_signal PUBLIC scl::linalg scl::common)
