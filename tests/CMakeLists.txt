find_package(Catch2 2.13 REQUIRED)
include(Catch)

# Catch's main and the shared fixtures, compiled once for both test programs.
add_library(psmesh_test_support OBJECT main.cpp support/test_support.cpp support/synthetic_volumes.cpp
  support/cgal_oracle.cpp support/contact_fixtures.cpp support/bullet_client.cpp)
psmesh_target_options(psmesh_test_support)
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

# Unit and integration tests that need nothing outside the repository. The end-to-end runs of the whole pipeline on
# the phantom (Catch tag [e2e]) get the ctest label e2e: the sanitizer pass leaves them out (see the Makefile).
file(GLOB PSMESH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(psmesh_tests $<TARGET_OBJECTS:psmesh_test_support> ${PSMESH_TEST_SOURCES})
psmesh_target_options(psmesh_tests)
if(PSMESH_SANITIZE)
  # The test bodies at -O0 (compile time: Catch's assertion macros under the sanitizers); the code under test and
  # the shared fixtures keep the build type's -O1.
  target_compile_options(psmesh_tests PRIVATE -O0)
endif()
target_link_libraries(psmesh_tests PRIVATE psmesh_test_support psmesh_cli_commands)
add_dependencies(psmesh_tests psmesh psmesh_api)  # test_install_package installs both
catch_discover_tests(psmesh_tests TEST_SPEC "~[e2e]~[.]~[qa_report]" PROPERTIES TIMEOUT 600)
# The QA page's test cases share one in-process pipeline run of the phantom (test_qa_report.cpp, phantom_run()): one
# ctest entry runs them all in one process, so the run is made once, not once per case (about 100 s each under ASan).
add_test(NAME "QA report: every [qa_report] test case on one in-process phantom run" COMMAND psmesh_tests "[qa_report]")
# COST: started first on a clean clone (no ctest cost data yet), so that it does not run alone at the end.
set_tests_properties("QA report: every [qa_report] test case on one in-process phantom run" PROPERTIES TIMEOUT 900
                     COST 1000)
catch_discover_tests(psmesh_tests TEST_SPEC "[e2e]" PROPERTIES TIMEOUT 900 LABELS e2e)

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
  target_link_libraries(psmesh_data_tests PRIVATE psmesh_test_support)
  target_compile_definitions(psmesh_data_tests PRIVATE PSMESH_DATA_DIR="${PSMESH_DATA_DIR}")
  add_dependencies(psmesh_data_tests psmesh)
  catch_discover_tests(psmesh_data_tests TEST_PREFIX "data: " PROPERTIES TIMEOUT 900 LABELS data)
else()
  message(STATUS "psmesh: ${PSMESH_DATA_DIR} not found; real-exam tests are disabled")
  add_test(NAME real_exam_tests_need_shared_data COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(real_exam_tests_need_shared_data PROPERTIES DISABLED TRUE)
endif()
