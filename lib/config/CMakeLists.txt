add_library(scl_config loader.cpp document.cpp fields.cpp writer.cpp)
add_library(scl::config ALIAS scl_config)
target_link_libraries(scl_config PUBLIC scl::agent scl::plant scl::signal scl::sysid PRIVATE yaml-cpp fmt::fmt)
