find_package(Catch2 2 REQUIRED)

add_library(scl_test_main STATIC main.cpp)
target_link_libraries(scl_test_main PUBLIC Catch2::Catch2)
target_include_directories(scl_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})  # shared test helpers
target_compile_definitions(scl_test_main PUBLIC
  SCL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SCL_BINARY="$<TARGET_FILE:scl>")

# One test binary per lib/ module, mirroring lib/. Long statistical checks are tagged [.long]
# (hidden by default; ctest label `long`, run by `scripts/test --long`).
function(scl_add_test module)
  cmake_parse_arguments(T "LONG" "" "SOURCES;LIBS" ${ARGN})
  add_executable(test_${module} ${T_SOURCES})
  target_link_libraries(test_${module} PRIVATE scl_test_main ${T_LIBS})
  add_test(NAME ${module} COMMAND test_${module})
  set_tests_properties(${module} PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  if(T_LONG)  # the module has [.long] tests
    add_test(NAME ${module}_long COMMAND test_${module} "[.long]")
    set_tests_properties(${module}_long PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} LABELS long)
  endif()
  if(module STREQUAL "apps")  # runs the binary
    add_dependencies(test_${module} scl)
  endif()
endfunction()

set(SCL_TEST_MODULES "linalg;plant;signal;agent;sysid;interval;safety;curriculum;config;io;experiment;apps" CACHE STRING
    "test modules to build (developer option for partial builds)")
foreach(dir ${SCL_TEST_MODULES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# The hot loops under EIGEN_RUNTIME_NO_MALLOC and an operator-new counter (every build type;
# needs every module's library target, so not part of SCL_TEST_MODULES).
add_subdirectory(no_malloc)

# The plotting scripts (Python, /usr/bin/python3), checked on small generated results.
add_subdirectory(scripts)
