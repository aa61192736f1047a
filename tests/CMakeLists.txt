find_package(Catch2 2.13 REQUIRED)
include(Catch)

# Catch's main and the shared fixtures, compiled once for both test programs.
add_library(psmesh_test_support OBJECT main.cpp support/test_support.cpp support/synthetic_volumes.cpp
  support/cgal_oracle.cpp support/contact_fixtures.cpp support/bullet_client.cpp)
psmesh_target_options(psmesh_test_support)
# Catch's own main: -O1 is half the compile time of -O3 and runs nothing heavy.
set_source_files_properties(main.cpp PROPERTIES COMPILE_OPTIONS $<$<NOT:$<CONFIG:Debug>>:-O1>)
# The CGAL oracle and test_assemble.cpp instantiate CGAL templates that the library instantiates too (AABB trees,
# self-intersection tests); the linker keeps one copy of each, perhaps theirs, so they are optimised like the library's
# CGAL files (-O2 under the sanitizers, see the top-level CMakeLists.txt).
if(PSMESH_SANITIZE)
  set_source_files_properties(support/cgal_oracle.cpp unit/test_assemble.cpp PROPERTIES COMPILE_OPTIONS -O2)
else()
  set_source_files_properties(unit/test_assemble.cpp PROPERTIES COMPILE_OPTIONS $<$<CONFIG:Release>:-O3>)
endif()
target_link_libraries(psmesh_test_support PUBLIC psmesh_lib Catch2::Catch2 CGAL::CGAL ${ITK_LIBRARIES} TinyGLTF::TinyGLTF
  draco::draco)
target_include_directories(psmesh_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Bullet soft bodies (Debian libbullet-dev) load the exported tet meshes in test_volume_solvers.cpp.
target_include_directories(psmesh_test_support SYSTEM PUBLIC /usr/include/bullet)
target_link_libraries(psmesh_test_support PUBLIC BulletSoftBody BulletDynamics BulletCollision LinearMath)
target_compile_definitions(psmesh_test_support PUBLIC
  PSMESH_CLI_PATH="$<TARGET_FILE:psmesh>"
  PSMESH_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/tmp"
  PSMESH_BUILD_DIR="${CMAKE_BINARY_DIR}")

# The test programs' own sources: compiled as unity batches (each suite parses Catch, the psmesh headers and their
# templates once per batch instead of once per file: about half the compile time), and the test bodies at -O1 (-O0
# under the sanitizers: Catch's assertion macros), while the code under test and the shared fixtures keep the build
# type's optimisation. So the suites define no two helpers of one name at file scope (shared ones live in
# support/test_support.h) and open the fixture namespaces instead of using-directives.
function(psmesh_test_build_options target)
  set_target_properties(${target} PROPERTIES UNITY_BUILD ${PSMESH_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 8)
  if(PSMESH_SANITIZE)
    target_compile_options(${target} PRIVATE -O0)
  else()
    target_compile_options(${target} PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O1>)  # a Debug build keeps -O0
  endif()
endfunction()

# Unit and integration tests that need nothing outside the repository. The end-to-end runs of the whole pipeline on
# the phantom (Catch tag [e2e]) get the ctest label e2e: the sanitizer pass leaves them out (see the Makefile).
file(GLOB PSMESH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(psmesh_tests $<TARGET_OBJECTS:psmesh_test_support> ${PSMESH_TEST_SOURCES})
psmesh_target_options(psmesh_tests)
psmesh_test_build_options(psmesh_tests)
# ITK bundles its own Eigen, which cannot share a translation unit with the system Eigen of the other suites.
set_source_files_properties(unit/test_dicom.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
target_link_libraries(psmesh_tests PRIVATE psmesh_test_support psmesh_cli_commands)
add_dependencies(psmesh_tests psmesh psmesh_api)  # test_install_package installs both
catch_discover_tests(psmesh_tests TEST_SPEC "~[e2e]~[.]~[qa_report]" PROPERTIES TIMEOUT 600)
# The QA page's test cases share one in-process pipeline run of the phantom (test_qa_report.cpp, phantom_run()): one
# ctest entry runs them all in one process, so the run is made once, not once per case (about 100 s each under ASan).
add_test(NAME "QA report: every [qa_report] test case on one in-process phantom run" COMMAND psmesh_tests "[qa_report]")
# COST: started first on a clean clone (no ctest cost data yet), so that it does not run alone at the end.
set_tests_properties("QA report: every [qa_report] test case on one in-process phantom run" PROPERTIES TIMEOUT 900
                     COST 1000)
# COST (here and for the real-exam tests): the long runs start first on a clean clone, which has no ctest cost data
# yet, so that the short tests fill the last minutes instead of one long run going on alone.
catch_discover_tests(psmesh_tests TEST_SPEC "[e2e]" PROPERTIES TIMEOUT 900 LABELS e2e COST 100)

# Tests on the real exams in ../shared/data (or $PSMESH_DATA). Without the folder they are reported as not run
# (ctest "Disabled"); .ci/run refuses to start without it, so CI always runs them.
set(PSMESH_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Real evaluation cases (see ../shared/data/README.md)")
get_filename_component(PSMESH_DATA_DIR "${PSMESH_DATA_DIR}" ABSOLUTE)
file(GLOB PSMESH_DATA_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/data/*.cpp)
if(NOT PSMESH_BUILD_DATA_TESTS)
  message(STATUS "psmesh: real-exam tests not built (PSMESH_BUILD_DATA_TESTS=OFF)")
elseif(EXISTS "${PSMESH_DATA_DIR}/README.md")
  add_executable(psmesh_data_tests $<TARGET_OBJECTS:psmesh_test_support> ${PSMESH_DATA_TEST_SOURCES})
  psmesh_target_options(psmesh_data_tests)
  psmesh_test_build_options(psmesh_data_tests)
  target_link_libraries(psmesh_data_tests PRIVATE psmesh_test_support)
  target_compile_definitions(psmesh_data_tests PRIVATE PSMESH_DATA_DIR="${PSMESH_DATA_DIR}")
  add_dependencies(psmesh_data_tests psmesh)
  catch_discover_tests(psmesh_data_tests TEST_PREFIX "data: " PROPERTIES TIMEOUT 900 LABELS data COST 200)
else()
  message(STATUS "psmesh: ${PSMESH_DATA_DIR} not found; real-exam tests are disabled")
  add_test(NAME real_exam_tests_need_shared_data COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(real_exam_tests_need_shared_data PROPERTIES DISABLED TRUE)
endif()
