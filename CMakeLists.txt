cmake_minimum_required(VERSION 3.20)
project(scl VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SCL_BUILD_TESTS "Build the Catch2 test suite" ON)
option(SCL_BUILD_BENCH "Build the Google Benchmark binaries" OFF)
option(SCL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(SCL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

option(SCL_FUZZ "Build the libFuzzer targets in fuzz/ (clang; instruments the whole tree)" OFF)
if(SCL_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SCL_FUZZ needs clang: -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

add_compile_options(-Wall -Wextra -Wpedantic)

include(GNUInstallDirs)
# Where `cmake --install` puts the Python package scl_results. The default is on the path of
# Debian's /usr/bin/python3 for the prefix /usr (the .deb's); for another prefix set it to a
# directory on that Python's path, or point PYTHONPATH at <prefix>/<this directory>.
set(SCL_INSTALL_PYTHONDIR "lib/python3/dist-packages" CACHE STRING
    "install directory of the Python package scl_results, relative to the prefix")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(ZLIB REQUIRED)  # run packs (lib/io/run_pack.cpp); a dependency of libhdf5-dev anyway
find_package(Threads REQUIRED)

# scl::hdf5, the HDF5 that lib/io links: by default the static libhdf5 (with its szip/libaec)
# where the system has one, as Debian's libhdf5-dev does. The shared libhdf5 of Debian 12 pulls
# in ~30 further libraries (curl, gnutls, ldap, krb5, ... for its S3 driver, which scl does not
# use), and loading them was most of scl's start-up: `scl --version` took 12 ms of CPU against
# 4 ms linked statically, and `scl run msd/safe_curriculum` 0.93x the wall time (farm-bench -n 9).
option(SCL_HDF5_STATIC "link the static libhdf5 where one is found" ON)
add_library(scl_hdf5 INTERFACE)
add_library(scl::hdf5 ALIAS scl_hdf5)
set(_scl_hdf5_static "")
if(SCL_HDF5_STATIC)
  list(GET HDF5_C_LIBRARIES 0 _scl_hdf5_first)
  get_filename_component(_scl_hdf5_dir "${_scl_hdf5_first}" DIRECTORY)
  find_library(SCL_HDF5_STATIC_LIB NAMES libhdf5.a PATHS "${_scl_hdf5_dir}" NO_DEFAULT_PATH)
  find_library(SCL_SZ_STATIC_LIB NAMES libsz.a)
  find_library(SCL_AEC_STATIC_LIB NAMES libaec.a)
  if(SCL_HDF5_STATIC_LIB AND SCL_SZ_STATIC_LIB AND SCL_AEC_STATIC_LIB)
    set(_scl_hdf5_static "${SCL_HDF5_STATIC_LIB}")
  endif()
endif()
if(_scl_hdf5_static)
  message(STATUS "scl: static HDF5 ${_scl_hdf5_static}")
  target_include_directories(scl_hdf5 SYSTEM INTERFACE ${HDF5_C_INCLUDE_DIRS})
  target_compile_definitions(scl_hdf5 INTERFACE ${HDF5_C_DEFINITIONS})
  target_link_libraries(scl_hdf5 INTERFACE "${_scl_hdf5_static}" "${SCL_SZ_STATIC_LIB}"
                        "${SCL_AEC_STATIC_LIB}" ZLIB::ZLIB Threads::Threads ${CMAKE_DL_LIBS} m)
else()
  message(STATUS "scl: shared HDF5")
  target_link_libraries(scl_hdf5 INTERFACE HDF5::HDF5)
endif()

configure_file(lib/common/version.hpp.in ${CMAKE_BINARY_DIR}/generated/scl/version.hpp @ONLY)

add_subdirectory(lib)
add_subdirectory(apps)

# Installed layout (GNUInstallDirs): bin/scl; share/scl/configs/ (every config, also built into
# the binary); share/scl/notebooks/explore.ipynb; the Python reader under SCL_INSTALL_PYTHONDIR;
# README and docs/ under share/doc/scl/.
install(DIRECTORY configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/scl/configs
        FILES_MATCHING PATTERN "*.yaml")
install(DIRECTORY python/scl_results DESTINATION ${SCL_INSTALL_PYTHONDIR}
        FILES_MATCHING PATTERN "*.py")
install(FILES docs/notebooks/explore.ipynb DESTINATION ${CMAKE_INSTALL_DATADIR}/scl/notebooks)
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs
        FILES_MATCHING PATTERN "*.md" PATTERN "*.png" PATTERN "notebooks" EXCLUDE)

# `cpack -G DEB` in the build directory: a Debian package for /usr. The shared-library
# dependencies of bin/scl are found by dpkg-shlibdeps (libyaml-cpp0.7, libspdlog1.10-fmt9, libfmt9,
# zlib1g, libc6, libstdc++6, libgcc-s1 on Debian 12; libhdf5-103-1 too with SCL_HDF5_STATIC=OFF); the Python reader needs
# numpy and h5py; pandas, matplotlib and Jupyter are for its DataFrames and the notebook.
# cpack (and `make install`) install what is built and do not build `all` first, so that a
# package needs the scl target only (scripts/package-test builds it), not the test suite.
set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY ON)
set(CPACK_PACKAGE_NAME scl)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "safe curriculum learning of tracking controllers for unknown linear systems")
set(CPACK_PACKAGE_CONTACT "scl developers <scl@localhost>")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "python3, python3-numpy, python3-h5py")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS
    "python3-pandas, python3-matplotlib, jupyter-nbconvert, python3-ipykernel")
include(CPack)

if(SCL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(SCL_FUZZ)
  add_subdirectory(fuzz)
endif()
