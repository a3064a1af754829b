add_library(scl_curriculum kernel_transfer.cpp)
add_library(scl::curriculum ALIAS scl_curriculum)
target_link_libraries(scl_curriculum PUBLIC scl::common Eigen3::Eigen)
