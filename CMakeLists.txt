# PnPNet-C++: root build. One library per code folder; dependencies point one way:
# autograd <- layers <- pnpnet <- train, with data beside (see docs/architecture.md).
cmake_minimum_required(VERSION 3.22)
project(pnpnet_cpp VERSION 0.1.0 LANGUAGES CXX C)  # C: for FindHDF5's checks

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PNP_BUILD_TESTS "Build the GoogleTest suite" ${PROJECT_IS_TOP_LEVEL})
option(PNP_BUILD_BENCH "Build the Google Benchmark cases in bench/" ${PROJECT_IS_TOP_LEVEL})
option(PNP_WERROR "Treat compiler warnings as errors" OFF)
option(PNP_NATIVE "Compile with -march=native (off: portable; hot kernels still dispatch at run time)" OFF)
set(PNP_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address;undefined")
option(PNP_MPI "Data-parallel training on MPI (mpirun -np K pnp_train), when an MPI is found (libopenmpi-dev)" ON)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PnpCompileOptions)
include(PnpTesting)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(nlohmann_json 3 REQUIRED)
if(PNP_MPI)
  find_package(MPI COMPONENTS C)  # its C API (train/distributed.cpp)
  if(NOT MPI_C_FOUND)
    message(STATUS "PNP_MPI: no MPI found (apt-get install libopenmpi-dev openmpi-bin): pnp_train runs in one process")
  endif()
endif()

add_subdirectory(autograd)
add_subdirectory(layers)
add_subdirectory(data)
add_subdirectory(pnpnet)
add_subdirectory(train)

if(PNP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(PNP_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
