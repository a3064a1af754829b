add_library(scl_sysid regression.cpp least_squares_identifier.cpp instrumental_identifier.cpp
            uncertain_model.cpp)
add_library(scl::sysid ALIAS scl_sysid)
target_link_libraries(scl_sysid PUBLIC scl::common Eigen3::Eigen)
