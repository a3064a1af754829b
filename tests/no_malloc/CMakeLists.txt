# test_no_malloc: the hot loops under Eigen's heap guard and an operator-new counter (see
# hot_loops_test.cpp). The lib/ sources that the stage runner needs are compiled again into this
# one binary with alloc_guard.hpp force-included and NDEBUG undefined, in every build type: the
# translation units that include Eigen must agree on EIGEN_RUNTIME_NO_MALLOC and eigen_assert, so
# the binary links no scl_* library (only scl_common's include paths and the external packages).
set(SCL_NO_MALLOC_LIBS scl_linalg scl_plant scl_signal scl_agent scl_sysid scl_interval
    scl_safety scl_curriculum scl_experiment scl_config)
set(SCL_NO_MALLOC_SOURCES)
foreach(lib ${SCL_NO_MALLOC_LIBS})
  get_target_property(dir ${lib} SOURCE_DIR)
  get_target_property(sources ${lib} SOURCES)
  foreach(s ${sources})
    list(APPEND SCL_NO_MALLOC_SOURCES ${dir}/${s})
  endforeach()
endforeach()

add_executable(test_no_malloc alloc_guard.cpp hot_loops_test.cpp ${SCL_NO_MALLOC_SOURCES})
target_link_libraries(test_no_malloc PRIVATE scl_test_main scl::common Eigen3::Eigen yaml-cpp
                      fmt::fmt spdlog::spdlog)
target_compile_options(test_no_malloc PRIVATE -UNDEBUG
                       -include ${CMAKE_CURRENT_SOURCE_DIR}/alloc_guard.hpp)
# Named frames in the backtraces of forbidden allocations.
set_target_properties(test_no_malloc PROPERTIES ENABLE_EXPORTS ON)
add_test(NAME no_malloc COMMAND test_no_malloc)
set_tests_properties(no_malloc PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
