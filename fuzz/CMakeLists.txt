# libFuzzer targets (issue 7). Included from the top level when SCL_FUZZ is ON, which also
# compiles the whole tree with -fsanitize=fuzzer-no-link,address,undefined so that lib/ code is
# instrumented for coverage. Needs clang. scripts/fuzz configures, builds and runs them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "fuzz/ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
endif()

function(scl_add_fuzzer name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${F_LIBS})
endfunction()

# bytes -> scl::config::load_string (YAML); only scl::InputError may escape.
scl_add_fuzzer(fuzz_config SOURCES fuzz_config.cpp LIBS scl::config)

# bytes -> result file -> scl::io::read_summary; only scl::RunError may escape. Raw HDF5 files
# and structured recipes (see the source).
scl_add_fuzzer(fuzz_hdf5_summary SOURCES fuzz_hdf5_summary.cpp LIBS scl::io scl::hdf5)
