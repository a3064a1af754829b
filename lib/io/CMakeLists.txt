add_library(scl_io hdf5_writer.cpp)
add_library(scl::io ALIAS scl_io)
target_link_libraries(scl_io PUBLIC scl::common PRIVATE ${HDF5_C_LIBRARIES} fmt::fmt)
target_include_directories(scl_io PRIVATE ${HDF5_C_INCLUDE_DIRS})
