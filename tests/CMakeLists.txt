find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB_RECURSE GFM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(gfm_tests ${GFM_TEST_SOURCES})
target_link_libraries(gfm_tests PRIVATE gfm GTest::gtest_main)
# The shared helpers (test_util.h, gradcheck.h, fmap_head.h) sit at the top of tests/; the
# library's private headers (src/) are tested too.
target_include_directories(gfm_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(gfm_tests PRIVATE
  GFM_SHARED_DATA="${PROJECT_SOURCE_DIR}/../shared/data"
  GFM_APP_DIR="$<TARGET_FILE_DIR:gfm-match>")
# Tests named Slow* (long runs, real datasets) get the label "slow"; the rest "fast" (the default suite).
# A parameterized test's case is named by its name generator (Meshes/LaplacianOnMesh.MassSumsToArea/
# bumpy_sphere), without gtest's print of the value after it.
gtest_discover_tests(gfm_tests TEST_FILTER "-Slow*" NO_PRETTY_VALUES PROPERTIES LABELS fast DISCOVERY_TIMEOUT 60)
gtest_discover_tests(gfm_tests TEST_FILTER "Slow*" NO_PRETTY_VALUES PROPERTIES LABELS slow DISCOVERY_TIMEOUT 60)
# The app tests run the executables: build them before the tests.
add_dependencies(gfm_tests gfm-match gfm-eval gfm-synth gfm-train)
# The layers' checker (scripts/check-layers.sh) passes on the tree and fails on planted upward includes.
add_test(NAME Layers.CheckerPassesOnTheTreeAndFailsOnUpwardIncludes
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_check_layers.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(Layers.CheckerPassesOnTheTreeAndFailsOnUpwardIncludes PROPERTIES LABELS fast)
