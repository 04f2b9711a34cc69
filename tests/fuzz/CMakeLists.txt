# libFuzzer harnesses (GFM_FUZZ=ON, clang): one executable per reader, linked with libFuzzer.
# The text seeds are under corpus/<harness>/; fuzz_seeds writes the binary ones (a tetrahedron
# as binary OFF, PLY and STL; a model and a checkpoint by save_model) into the build folder.
set(GFM_FUZZ_HARNESSES fuzz_mesh fuzz_correspondence fuzz_model_file fuzz_config)
foreach(h ${GFM_FUZZ_HARNESSES})
  add_executable(${h} ${h}.cpp)
  target_link_libraries(${h} PRIVATE gfm nlohmann_json::nlohmann_json)
  target_include_directories(${h} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_options(${h} PRIVATE -fsanitize=fuzzer)
endforeach()
add_executable(fuzz_seeds fuzz_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE gfm)
target_include_directories(fuzz_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
