# Every config under configs/ is compiled into the binary, so `scl run msd/flat_online` (and `scl`,
# `scl bench`) work from any directory. A glob, unlike the source lists: a new config must not be
# left out by forgetting a list (tests/apps/cli_test.cpp checks every file is built in).
file(GLOB_RECURSE config_files CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/configs
  ${PROJECT_SOURCE_DIR}/configs/*.yaml)
list(SORT config_files)
set(SCL_EMBEDDED_CONFIGS "")
foreach(f ${config_files})
  string(REGEX REPLACE "\\.yaml$" "" cfg "${f}")
  list(APPEND SCL_EMBEDDED_CONFIGS ${cfg})
endforeach()
set(SCL_DEFAULT_CONFIG msd/safe_curriculum)
set(embedded_cpp ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cpp)
set(entries "")
foreach(cfg ${SCL_EMBEDDED_CONFIGS})
  set(path ${PROJECT_SOURCE_DIR}/configs/${cfg}.yaml)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${path})
  file(READ ${path} text)
  string(APPEND entries "  {\"${cfg}\", R\"scl_cfg(${text})scl_cfg\"},\n")
endforeach()
file(WRITE ${embedded_cpp}.in
"#include \"embedded_configs.hpp\"\nnamespace scl::app {\nconst std::vector<EmbeddedConfig>& embedded_configs() {\n  static const std::vector<EmbeddedConfig> k{\n${entries}  };\n  return k;\n}\nconst char* default_config_name() { return \"${SCL_DEFAULT_CONFIG}\"; }\n}  // namespace scl::app\n")
configure_file(${embedded_cpp}.in ${embedded_cpp} COPYONLY)

add_executable(scl main.cpp common.cpp cmd_run.cpp cmd_validate.cpp cmd_optimum.cpp cmd_sweep.cpp
  cmd_bench.cpp cmd_merge.cpp cmd_stats.cpp cmd_unpack.cpp optimum_check.cpp shard_pack.cpp ${embedded_cpp})
target_include_directories(scl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(scl PRIVATE scl::experiment scl::config scl::io CLI11::CLI11 spdlog::spdlog
  fmt::fmt Threads::Threads)
install(TARGETS scl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# Built with the install RPATH (none): every library it needs resolves by SONAME from the system
# directories (Debian's HDF5 is linked through the symlink directory hdf5/serial/, but its
# libhdf5_serial.so.103 lives in /usr/lib/<triplet>), and CMake's install-time RPATH rewrite
# fails on the build RPATH it derives from that directory (a trailing ':').
set_target_properties(scl PROPERTIES BUILD_WITH_INSTALL_RPATH ON)
