# HDF5 lives here only: it is linked PRIVATE, and hdf5_handle.hpp (which includes hdf5.h) is not
# included by the public header. experiment/record.hpp is header-only plain structs, so scl_io
# does not link scl_experiment (which may link scl_io).
add_library(scl_io hdf5_writer.cpp summary_table.cpp hdf5_summary.cpp hdf5_handle.cpp atomic_file.cpp run_pack.cpp)
add_library(scl::io ALIAS scl_io)
target_link_libraries(scl_io PUBLIC scl::common PRIVATE HDF5::HDF5 ZLIB::ZLIB fmt::fmt)
