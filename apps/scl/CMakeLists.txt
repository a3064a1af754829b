# The default experiment and the benchmark configs are compiled into the binary so `scl` and
# `scl bench` work from any directory.
set(SCL_EMBEDDED_CONFIGS
  msd/one_mass msd/flat_online msd/flat_offline msd/curriculum msd/curriculum_noise
  msd/safe_curriculum
  quadrotor/flat quadrotor/curriculum)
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
  cmd_bench.cpp cmd_merge.cpp cmd_stats.cpp optimum_check.cpp ${embedded_cpp})
target_include_directories(scl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(scl PRIVATE scl::experiment scl::config scl::io CLI11::CLI11 spdlog::spdlog
  fmt::fmt Threads::Threads)
