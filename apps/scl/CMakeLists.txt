add_executable(scl main.cpp)
target_link_libraries(scl PRIVATE scl::experiment scl::config scl::io CLI11::CLI11 spdlog::spdlog fmt::fmt)
