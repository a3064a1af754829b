scl_add_test(apps SOURCES cli_test.cpp faults_test.cpp reliability_test.cpp LIBS scl::common)
