# Hot code (step, policy_input, project) is inline in propagation.hpp so that a test translation
# unit built with EIGEN_RUNTIME_NO_MALLOC checks it; propagation.cpp holds setup only.
add_library(scl_interval propagation.cpp)
add_library(scl::interval ALIAS scl_interval)
target_link_libraries(scl_interval PUBLIC Eigen3::Eigen scl::common)
