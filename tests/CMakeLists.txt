find_package(Catch2 2 REQUIRED)

add_library(scl_test_main STATIC main.cpp)
target_link_libraries(scl_test_main PUBLIC Catch2::Catch2)
target_compile_definitions(scl_test_main PUBLIC
  SCL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SCL_BINARY="$<TARGET_FILE:scl>")

# One test binary per lib/ module, mirroring lib/. Long statistical checks are tagged [.long]
# (hidden by default; `scripts/test --long` runs them).
function(scl_add_test module)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(test_${module} ${T_SOURCES})
  target_link_libraries(test_${module} PRIVATE scl_test_main ${T_LIBS})
  add_test(NAME ${module} COMMAND test_${module})
  set_tests_properties(${module} PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  add_dependencies(test_${module} scl)
endfunction()

foreach(dir linalg plant signal agent config io experiment apps)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
