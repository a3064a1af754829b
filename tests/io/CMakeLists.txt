scl_add_test(io SOURCES hdf5_writer_test.cpp summary_table_test.cpp LIBS scl::io HDF5::HDF5)
