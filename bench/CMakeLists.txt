# Benchmarks (built only with -DGFM_BUILD_BENCH=ON).
add_executable(bench_nn bench_nn.cpp)
target_link_libraries(bench_nn PRIVATE gfm)

# Optional comparison against FLANN's exact single kd-tree (header-only use; needs lz4 headers).
find_path(GFM_FLANN_INCLUDE flann/flann.hpp)
find_path(GFM_LZ4_INCLUDE lz4.h)
if(GFM_FLANN_INCLUDE AND GFM_LZ4_INCLUDE)
  target_include_directories(bench_nn SYSTEM PRIVATE ${GFM_FLANN_INCLUDE} ${GFM_LZ4_INCLUDE})
  target_compile_definitions(bench_nn PRIVATE GFM_BENCH_FLANN)
  find_library(GFM_LZ4_LIB lz4)
  if(GFM_LZ4_LIB)
    target_link_libraries(bench_nn PRIVATE ${GFM_LZ4_LIB})
  endif()
endif()

# Geometry-core benchmarks against the Python peers (bench/run_geometry_bench.sh).
add_executable(bench_eigs bench_eigs.cpp)
target_link_libraries(bench_eigs PRIVATE gfm Spectra::Spectra)
add_executable(bench_zoomout bench_zoomout.cpp)
target_link_libraries(bench_zoomout PRIVATE gfm)

# Feature extractor and training step, side by side with PyTorch (bench/run_network_bench.sh).
# One file per subcommand (network/main.cpp lists them).
file(GLOB GFM_BENCH_NETWORK_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/network/*.cpp)
add_executable(bench_network ${GFM_BENCH_NETWORK_SOURCES})
target_link_libraries(bench_network PRIVATE gfm nlohmann_json::nlohmann_json)

# ZoomOut started from the ground-truth map: the refinement's own error on a dataset.
add_executable(bench_zoomout_gt bench_zoomout_gt.cpp)
target_link_libraries(bench_zoomout_gt PRIVATE gfm)

# The gradient's collectives on their own (bench/README.md, "Several processes"); needs MPI.
if(MPI_CXX_FOUND)
  add_executable(bench_collectives bench_collectives.cpp)
  target_link_libraries(bench_collectives PRIVATE gfm MPI::MPI_CXX)
endif()
