add_library(scl_common INTERFACE)
add_library(scl::common ALIAS scl_common)
target_include_directories(scl_common INTERFACE ${PROJECT_SOURCE_DIR}/lib ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(scl_common INTERFACE Eigen3::Eigen)
