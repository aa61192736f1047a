# ThreadSanitizer tests of psmesh's parallel parts (issue 9), configured with -DPSMESH_BUILD_TSAN=ON in a build folder
# of its own and built as the one target psmesh_tsan_tests (`ninja psmesh_tsan_tests`, never `all`: psmesh_lib and
# the CLI are not needed here and take 20+ minutes on 2 cores).
#
# The program compiles, with -fsanitize=thread, only the sources of the code that runs threads and what that code
# calls: the list is closed under "what these files call" (the link fails otherwise) and holds nothing else (every
# object is referenced). No ITK, TinyGLTF, Draco or TetGen; CHOLMOD (laplacian.cpp's direct method) and GMP/MPFR
# (CGAL) are linked uninstrumented. The threads of psmesh:
#   pipeline/parallel.h (run_workers)   its worker pool; used by the files marked (*) below
#   pipeline/limits.cpp                 RunWatchdog's thread
#   pipeline/progress.cpp, console.cpp  the Progress sink called from worker threads (resample reports per slice)
# Left out: processes, not threads (pipeline/cli/batch.cpp, stages/evaluate/evaluate_cases.cpp); ITK's own thread
# pool (stages/preprocess/smooth.cpp, the ITK baselines), which is not psmesh code and not instrumented.
if(PSMESH_SANITIZE)
  message(FATAL_ERROR "PSMESH_BUILD_TSAN cannot be combined with PSMESH_SANITIZE (ThreadSanitizer excludes ASan): "
                      "use a build folder of its own")
endif()

find_package(Catch2 2.13 REQUIRED)
include(Catch)

set(PSMESH_TSAN_SOURCES
  # pipeline: grids and volumes, progress, the console (a Progress sink), limits.
  pipeline/geometry.cpp pipeline/volume.cpp pipeline/progress.cpp pipeline/console.cpp pipeline/limits.cpp
  # segment: the deformation loop (*) and everything it calls; correspondence (*), self_intersection (*),
  # intermesh (*), intersection_guard (*), rasterize (*) and contact_closing (*) run workers of their own.
  stages/segment/quad_sphere.cpp stages/segment/laplacian.cpp stages/segment/features.cpp
  stages/segment/contact_closing.cpp
  stages/segment/correspondence.cpp stages/segment/displacement.cpp stages/segment/self_intersection.cpp
  stages/segment/intermesh.cpp stages/segment/intersection_guard.cpp stages/segment/rasterize.cpp
  stages/segment/deform.cpp
  # preprocess: Perona-Malik diffusion (*) and trilinear resampling (*), without ITK.
  stages/preprocess/diffusion.cpp stages/preprocess/resample.cpp
  # evaluate: the mask metrics' distance transform (*); validate: surface distances (*).
  stages/evaluate/metrics.cpp stages/validate/surface_distance.cpp)
list(TRANSFORM PSMESH_TSAN_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)

# Catch's main (tests/main.cpp: the whole Catch runner) runs on one thread only; compiled at -O0 without TSan it
# takes 15 s instead of 45-55 s. Every test body, and every psmesh source, is instrumented.
add_library(psmesh_tsan_main OBJECT ${PROJECT_SOURCE_DIR}/tests/main.cpp)
target_compile_options(psmesh_tsan_main PRIVATE -O0 -g0)
target_link_libraries(psmesh_tsan_main PRIVATE Catch2::Catch2)

add_executable(psmesh_tsan_tests
  ${PSMESH_TSAN_SOURCES}
  $<TARGET_OBJECTS:psmesh_tsan_main>
  ${PROJECT_SOURCE_DIR}/tests/support/synthetic_volumes.cpp
  test_tsan_deform.cpp
  test_tsan_guard.cpp
  test_tsan_kernels.cpp
  test_tsan_watchdog.cpp
  test_tsan_selfcheck.cpp
  ${PROJECT_SOURCE_DIR}/tests/unit/test_pipeline_parallel.cpp)  # the worker pool itself
psmesh_target_options(psmesh_tsan_tests)
target_compile_options(psmesh_tsan_tests PRIVATE -fsanitize=thread -O1 -g -fno-omit-frame-pointer)
target_link_options(psmesh_tsan_tests PRIVATE -fsanitize=thread)
target_include_directories(psmesh_tsan_tests PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
target_include_directories(psmesh_tsan_tests SYSTEM PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(psmesh_tsan_tests PRIVATE Catch2::Catch2 nlohmann_json::nlohmann_json Eigen3::Eigen
                                                Threads::Threads CGAL::CGAL ${CHOLMOD_LIBRARY})

# halt_on_error: the first report ends the test program with a failure exit code, so a race fails its ctest test.
set(PSMESH_TSAN_OPTIONS
    "halt_on_error=1:second_deadlock_stack=1:suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tsan.supp")
catch_discover_tests(psmesh_tsan_tests
                     PROPERTIES LABELS tsan TIMEOUT 300 ENVIRONMENT "TSAN_OPTIONS=${PSMESH_TSAN_OPTIONS}")
# The self-check (test_tsan_selfcheck.cpp, hidden from the run above): passes only when TSan reports its deliberate
# race, so a build without the sanitizer, or options that hide its reports, cannot pass silently.
add_test(NAME "tsan self-check: a deliberate data race is reported" COMMAND psmesh_tsan_tests "[tsan_selfcheck]")
set_tests_properties("tsan self-check: a deliberate data race is reported" PROPERTIES
                     LABELS tsan TIMEOUT 120 ENVIRONMENT "TSAN_OPTIONS=${PSMESH_TSAN_OPTIONS}"
                     PASS_REGULAR_EXPRESSION "WARNING: ThreadSanitizer: data race")
