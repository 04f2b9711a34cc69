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
# The Python module `gfm` (python/, docs/python.md): pybind11 bindings linked with the layers'
# static libraries, which are then compiled as position-independent code (-fPIC).
option(GFM_PYTHON "Build the Python module gfm (needs pybind11 and the Python headers)" OFF)
include(GNUInstallDirs)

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

# gfm_flags reaches only the project's own targets, never an installed package's consumers.
# Its -march decides Eigen's alignment and allocator, which code that passes Eigen objects
# across the library's interface must share: a matrix allocated by the library with AVX
# (32-byte alignment, Eigen's own aligned malloc) and freed by a consumer compiled without it
# (plain free) corrupts the heap, and the other way round. The values the library is compiled
# with are read here by preprocessing Eigen with its flags, and the installed targets pass
# them on (EIGEN_MAX_ALIGN_BYTES, EIGEN_MAX_STATIC_ALIGN_BYTES, EIGEN_MALLOC_ALREADY_ALIGNED).
string(TOUPPER "${CMAKE_BUILD_TYPE}" build_type)
separate_arguments(probe_flags UNIX_COMMAND "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${build_type}}")
get_target_property(flag_options gfm_flags INTERFACE_COMPILE_OPTIONS)
foreach(option ${flag_options})
  string(REGEX REPLACE "^SHELL:" "" option "${option}")
  separate_arguments(option UNIX_COMMAND "${option}")
  list(APPEND probe_flags ${option})
endforeach()
get_target_property(eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
list(TRANSFORM eigen_includes PREPEND -I)
set(macros "EIGEN_MAX_ALIGN_BYTES EIGEN_MAX_STATIC_ALIGN_BYTES EIGEN_MALLOC_ALREADY_ALIGNED")
file(WRITE ${PROJECT_BINARY_DIR}/eigen_abi.cpp "#include <Eigen/Core>\ngfm_eigen_abi ${macros}\n")
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -std=c++17 ${probe_flags} ${eigen_includes} -E eigen_abi.cpp
                WORKING_DIRECTORY ${PROJECT_BINARY_DIR} OUTPUT_VARIABLE eigen_abi ERROR_QUIET)
if(NOT eigen_abi MATCHES "gfm_eigen_abi ([0-9]+) ([0-9]+) ([0-9]+)")
  message(FATAL_ERROR "Could not read Eigen's alignment settings (${PROJECT_BINARY_DIR}/eigen_abi.cpp)")
endif()
set(GFM_EIGEN_ABI EIGEN_MAX_ALIGN_BYTES=${CMAKE_MATCH_1} EIGEN_MAX_STATIC_ALIGN_BYTES=${CMAKE_MATCH_2}
                  EIGEN_MALLOC_ALREADY_ALIGNED=${CMAKE_MATCH_3})

set(GFM_APPS gfm-match gfm-eval gfm-synth gfm-train)
# A shared object (the Python module) can only link static libraries of position-independent
# code. Every target gets -fPIC or -fPIE then; without the module nothing changes.
if(GFM_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()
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
      # The objects go into the layer's archive as its own sources do; linking the object
      # library instead would make it part of the layer's exported interface. What CGAL
      # needs at link time (GMP, MPFR, threads) reaches whoever links the layer, and CGAL's
      # compile flags do not reach the layer's other sources.
      target_sources(gfm_${layer} PRIVATE $<TARGET_OBJECTS:${object}>)
      target_link_libraries(gfm_${layer} INTERFACE $<LINK_ONLY:CGAL::CGAL>)
    else()
      target_sources(gfm_${layer} PRIVATE ${source})
    endif()
  endforeach()
  target_include_directories(gfm_${layer} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                                         PRIVATE ${PROJECT_SOURCE_DIR}/src)
  # Eigen's own OpenMP GEMM spins on a busy machine; the toolkit parallelizes its loops itself.
  target_compile_definitions(gfm_${layer} PUBLIC EIGEN_DONT_PARALLELIZE "$<INSTALL_INTERFACE:${GFM_EIGEN_ABI}>"
                                          PRIVATE _USE_MATH_DEFINES)
  target_compile_features(gfm_${layer} PUBLIC cxx_std_17)
  # The installed package names the layers gfm::util, gfm::mesh, ... as the aliases do here.
  set_target_properties(gfm_${layer} PROPERTIES EXPORT_NAME ${layer})
  # nlohmann_json is header-only and used only inside the library: consumers need none of it.
  target_link_libraries(gfm_${layer} PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX $<BUILD_INTERFACE:gfm_flags> ${below}
                                     PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
  set(below gfm_${layer})
endforeach()
target_link_libraries(gfm_mesh PRIVATE OpenMeshCore)
# Spectra is header-only: the installed package does not need it.
target_link_libraries(gfm_spectral PRIVATE $<BUILD_INTERFACE:Spectra::Spectra>)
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

# The installed package (examples/cpp, scripts/check-install.sh): the public headers, the
# layers' static libraries, the target gfm (their union) and the tools; find_package(gfm)
# gives the targets gfm::gfm and gfm::LAYER.
list(TRANSFORM GFM_LAYERS PREPEND gfm_ OUTPUT_VARIABLE layer_targets)
# Two components, which the Debian packages follow: tools (the executables) and dev (headers,
# libraries, the CMake package).
install(DIRECTORY include/gfm DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev FILES_MATCHING PATTERN "*.h")
install(TARGETS ${layer_targets} gfm EXPORT gfmTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
install(TARGETS ${GFM_APPS} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
set(GFM_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gfm)
install(EXPORT gfmTargets NAMESPACE gfm:: DESTINATION ${GFM_CMAKE_DIR} COMPONENT dev)
include(CMakePackageConfigHelpers)
# The static libraries' private dependencies are linked by their consumers: the package looks
# for MPI only when the library was built with it.
if(MPI_CXX_FOUND)
  set(GFM_PACKAGE_MPI ON)
else()
  set(GFM_PACKAGE_MPI OFF)
endif()
configure_package_config_file(cmake/gfmConfig.cmake.in ${PROJECT_BINARY_DIR}/gfmConfig.cmake
                              INSTALL_DESTINATION ${GFM_CMAKE_DIR})
# Before 1.0 a minor version may change the interface.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/gfmConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/gfmConfig.cmake ${PROJECT_BINARY_DIR}/gfmConfigVersion.cmake
        DESTINATION ${GFM_CMAKE_DIR} COMPONENT dev)

# Debian packages (`cpack -G DEB` in the build folder; scripts/check-deb.sh installs and runs
# them): gfm, the tools, whose shared-library dependencies dpkg-shlibdeps finds, and
# libgfm-dev, the headers, static libraries and CMake package, which depend on the -dev
# packages that find_package(gfm) looks for. The build's -march goes into the binaries: a
# package for other machines is built with -DGFM_MARCH=x86-64-v3 (or -DGFM_NATIVE=OFF).
set(CPACK_PACKAGE_NAME gfm)
set(CPACK_PACKAGE_VENDOR gfm)
set(CPACK_PACKAGE_CONTACT "gfm maintainers <gfm@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Dense correspondences between non-rigid 3D shapes (Deep Geometric Functional Maps)")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL tools dev)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME gfm)
set(CPACK_DEBIAN_TOOLS_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_DEV_PACKAGE_NAME libgfm-dev)
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)
set(gfm_dev_depends "libeigen3-dev, libcgal-dev, libopenmesh-dev, liblz4-dev, pkg-config")
if(MPI_CXX_FOUND)
  string(APPEND gfm_dev_depends ", libopenmpi-dev")
endif()
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS "${gfm_dev_depends}")
include(CPack)

if(GFM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(GFM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(GFM_PYTHON)
  add_subdirectory(python)
endif()

if(GFM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
