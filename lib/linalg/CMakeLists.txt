add_library(scl_linalg zoh.cpp dare.cpp eig.cpp)
add_library(scl::linalg ALIAS scl_linalg)
target_link_libraries(scl_linalg PUBLIC scl::common Eigen3::Eigen)
