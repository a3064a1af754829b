scl_add_test(sysid SOURCES identifier_test.cpp instrumental_test.cpp triangular_inverse_test.cpp LIBS scl::sysid)
# The identifier's allocation check is in tests/no_malloc.
