add_subdirectory(scl)
