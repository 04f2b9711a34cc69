cmake_minimum_required(VERSION 3.18)
project(gfm VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GFM_WERROR "Treat warnings as errors" OFF)
option(GFM_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
option(GFM_NATIVE "Optimize for the building machine (-march=native)" ON)
# A portable binary: an x86-64 level (x86-64, x86-64-v2, x86-64-v3, x86-64-v4) or any other
# -march value. When set, it replaces -march=native.
set(GFM_MARCH "" CACHE STRING "Target CPU (-march=VALUE); empty: native if GFM_NATIVE, else the compiler's default")
option(GFM_BUILD_TESTS "Build the test suite" ON)
option(GFM_BUILD_BENCH "Build the benchmarks (bench/)" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spectra REQUIRED)
find_package(CGAL REQUIRED)
find_package(OpenMesh REQUIRED CONFIG)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenMP REQUIRED)
# FLANN is used header-only; its headers reference LZ4 (index serialisation). Its pkg-config
# file is not used: it pulls in HDF5 and MPI.
find_package(PkgConfig REQUIRED)
find_path(FLANN_INCLUDE_DIR flann/flann.hpp REQUIRED)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
# MPI (Open MPI on Debian) lets gfm-match's batch mode split its pairs over ranks
# (include/gfm/util/mpi.h). Without it the tools are built as before and refuse mpirun.
option(GFM_MPI "Use MPI when CMake finds it" ON)
if(GFM_MPI)
  find_package(MPI COMPONENTS CXX)
endif()

set(GFM_WARNINGS -Wall -Wextra -Wpedantic -Wshadow)
if(GFM_WERROR)
  list(APPEND GFM_WARNINGS -Werror)
endif()

add_library(gfm_flags INTERFACE)
target_compile_options(gfm_flags INTERFACE ${GFM_WARNINGS})
if(GFM_MARCH)
  target_compile_options(gfm_flags INTERFACE -march=${GFM_MARCH})
elseif(GFM_NATIVE)
  target_compile_options(gfm_flags INTERFACE -march=native)
endif()
# GCC 12's intrinsic headers trip -Wmaybe-uninitialized under AVX and AVX-512 (see the header).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13
   AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64|i.86")
  target_compile_options(gfm_flags INTERFACE "SHELL:-include ${PROJECT_SOURCE_DIR}/cmake/gcc12_intrinsics.h")
endif()
if(GFM_SANITIZE)
  # -fno-sanitize-recover: undefined behaviour stops the program (and fails its test) instead
  # of printing a line and going on.
  target_compile_options(gfm_flags INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined
                                             -fno-omit-frame-pointer)
  target_link_options(gfm_flags INTERFACE -fsanitize=address,undefined)
endif()
# libFuzzer harnesses (tests/fuzz/README.md): the library is compiled with libFuzzer's coverage
# instrumentation and ASan+UBSan (any UB stops the run), the harnesses are linked with
# libFuzzer. clang only; build only the fuzz_* targets (scripts/fuzz.sh).
option(GFM_FUZZ "Build the libFuzzer harnesses of tests/fuzz (clang)" OFF)
if(GFM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GFM_FUZZ needs clang and libFuzzer (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  target_compile_options(gfm_flags INTERFACE -fsanitize=fuzzer-no-link,address,undefined
                                             -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(gfm_flags INTERFACE -fsanitize=address,undefined)
endif()

set(GFM_APPS gfm-match gfm-eval gfm-synth gfm-train)
# The library's layers, lowest first (README.md, "Layout"). Each is a static library of the
# sources in src/LAYER/, linked to the layer before it, so that a layer links against the
# layers below it and never above; scripts/check-layers.sh reads this list and fails on an
# include that goes upwards. The target `gfm` is their union, for the tools.
set(GFM_LAYERS util mesh spectral spatial fmaps data pointcloud eval nn train match)
# The two sources that use CGAL are compiled on their own: CGAL's targets add
# -frounding-math, which must not reach the numerical code (network, training). Of the
# geodesic code only the solvers (eval/geodesic.cpp) use CGAL; the oracle
# (eval/geodesic_oracle.cpp) and its disk cache (eval/geodesic_cache.cpp) do not.
set(GFM_CGAL_SOURCES mesh/remesh.cpp eval/geodesic.cpp)
file(GLOB folders LIST_DIRECTORIES true RELATIVE ${PROJECT_SOURCE_DIR}/src CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*)
foreach(folder ${folders})
  if(IS_DIRECTORY ${PROJECT_SOURCE_DIR}/src/${folder} AND NOT folder IN_LIST GFM_LAYERS)
    message(FATAL_ERROR "src/${folder}/ is not one of the layers in GFM_LAYERS (${GFM_LAYERS})")
  endif()
endforeach()
set(below "")
foreach(layer ${GFM_LAYERS})
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/${layer}/*.cpp)
  add_library(gfm_${layer} STATIC)
  add_library(gfm::${layer} ALIAS gfm_${layer})
  foreach(source ${sources})
    file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR}/src ${source})
    if(rel IN_LIST GFM_CGAL_SOURCES)
      string(REPLACE "/" "_" object gfm_cgal_${rel})
      string(REPLACE ".cpp" "" object ${object})
      add_library(${object} OBJECT ${source})
      target_include_directories(${object} PRIVATE ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src)
      target_compile_definitions(${object} PRIVATE EIGEN_DONT_PARALLELIZE CGAL_DISABLE_ROUNDING_MATH_CHECK=ON
                                                   _USE_MATH_DEFINES CGAL_EIGEN3_ENABLED)
      target_link_libraries(${object} PRIVATE Eigen3::Eigen OpenMP::OpenMP_CXX gfm_flags CGAL::CGAL)
      target_link_libraries(gfm_${layer} PRIVATE ${object})
    else()
      target_sources(gfm_${layer} PRIVATE ${source})
    endif()
  endforeach()
  target_include_directories(gfm_${layer} PUBLIC ${PROJECT_SOURCE_DIR}/include PRIVATE ${PROJECT_SOURCE_DIR}/src)
  # Eigen's own OpenMP GEMM spins on a busy machine; the toolkit parallelizes its loops itself.
  target_compile_definitions(gfm_${layer} PUBLIC EIGEN_DONT_PARALLELIZE PRIVATE _USE_MATH_DEFINES)
  target_link_libraries(gfm_${layer} PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX gfm_flags ${below}
                                     PRIVATE nlohmann_json::nlohmann_json)
  set(below gfm_${layer})
endforeach()
target_link_libraries(gfm_mesh PRIVATE OpenMeshCore)
target_link_libraries(gfm_spectral PRIVATE Spectra::Spectra)
# FLANN is used header-only; its headers reference LZ4 (index serialisation).
target_include_directories(gfm_pointcloud SYSTEM PRIVATE ${FLANN_INCLUDE_DIR})
target_link_libraries(gfm_pointcloud PRIVATE PkgConfig::LZ4)
if(MPI_CXX_FOUND)
  set_source_files_properties(src/util/mpi.cpp PROPERTIES COMPILE_DEFINITIONS GFM_WITH_MPI)
  target_link_libraries(gfm_util PRIVATE MPI::MPI_CXX)
endif()
add_library(gfm INTERFACE)
target_link_libraries(gfm INTERFACE gfm_match)

# CGAL's default-constructed Eigen_sparse_matrix leaves its is-symmetric flag unset, and the
# heat method swaps a new matrix with such a member (Surface_mesh_geodesic_distances_3::build):
# UBSan reports the load of that unset bool, which nothing reads afterwards. Under the
# sanitizers that one check is off for the one file that includes the heat method.
if(GFM_SANITIZE OR GFM_FUZZ)
  set_source_files_properties(src/eval/geodesic.cpp PROPERTIES COMPILE_OPTIONS -fno-sanitize=bool)
endif()

# GCC 12 reports a false -Wmaybe-uninitialized inside std::vector code that OpenMesh's
# importer instantiates; it is silenced for that file only (clang has no such warning).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/mesh/mesh.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()

foreach(app ${GFM_APPS})
  string(REPLACE "-" "_" src ${app})
  add_executable(${app} apps/${src}.cpp)
  target_link_libraries(${app} PRIVATE gfm CLI11::CLI11 nlohmann_json::nlohmann_json)
endforeach()

if(GFM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(GFM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(GFM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
