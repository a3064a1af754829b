scl_add_test(sysid SOURCES identifier_test.cpp LIBS scl::sysid)

# The hot loop under EIGEN_RUNTIME_NO_MALLOC: lib/sysid compiled again into this binary with the
# check enabled (eigen_assert needs NDEBUG undefined, also in Release).
set(SCL_SYSID_SOURCES regression.cpp least_squares_identifier.cpp uncertain_model.cpp)
list(TRANSFORM SCL_SYSID_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/lib/sysid/)
scl_add_test(sysid_no_malloc SOURCES no_malloc_test.cpp ${SCL_SYSID_SOURCES} LIBS scl::common)
target_compile_definitions(test_sysid_no_malloc PRIVATE EIGEN_RUNTIME_NO_MALLOC)
target_compile_options(test_sysid_no_malloc PRIVATE -UNDEBUG)
