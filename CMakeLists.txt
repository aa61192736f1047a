# psmesh: patient-specific organ meshes from CT/MR exams (AGPL-3.0-or-later, see LICENSE).
cmake_minimum_required(VERSION 3.22)
# ITK's HDF5 check compiles C, so C is enabled next to C++.
project(psmesh VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PSMESH_STRICT "Treat warnings as errors" OFF)
option(PSMESH_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(PSMESH_BUILD_TESTS "Build the Catch2 test suite" ON)
option(PSMESH_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(PSMESH_BUILD_DATA_TESTS "Build the tests on the real exams of ../shared/data (when the folder exists)" ON)
# Robustness builds (issue 9), each in a build folder of its own, building only its own targets (see the Makefile):
# libFuzzer targets of everything psmesh parses (clang), and ThreadSanitizer tests of the parallel parts.
option(PSMESH_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)
option(PSMESH_BUILD_TSAN "Build the ThreadSanitizer tests in tests/tsan/" OFF)
# Unity batches: about half the compile time of those files; OFF recompiles only the edited file.
option(PSMESH_UNITY_BUILD "Build the library's non-CGAL files and the test programs as unity batches" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PsmeshTargetOptions)

find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIONIFTI ITKIONRRD ITKIOMeta ITKIOGDCM ITKGDCM ITKIOPNG
  ITKImageGrid ITKImageIntensity ITKAnisotropicSmoothing ITKSmoothing
  ITKRegionGrowing ITKLevelSets ITKLabelVoting ITKLabelMap ITKMathematicalMorphology ITKThresholding)
include(PsmeshItkClangShim)
if(PSMESH_ITK_CLANG_SHIM)
  # Every C++ translation unit of a clang build (only macros: harmless where ITK is not included).
  add_compile_options("$<$<COMPILE_LANGUAGE:CXX>:SHELL:-include ${PSMESH_ITK_CLANG_SHIM}>")
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(TinyGLTF REQUIRED)  # Debian libtinygltf-dev (built without Draco)
find_package(draco REQUIRED)     # Debian libdraco-dev
# CHOLMOD (SuiteSparse, Debian libsuitesparse-dev): the direct_cholmod method of the Laplacian solver.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
# TetGen 1.5 (Debian libtet1.5-dev): the tetrahedralize stage; only stages/tetrahedralize/tetgen_mesh.cpp includes it.
find_path(TETGEN_INCLUDE_DIR tetgen.h REQUIRED)
find_library(TETGEN_LIBRARY tet REQUIRED)
# CGAL 5.5 is header-only (exact predicates for the intersection guard and the tests' independent checks).
find_package(CGAL 5.5 REQUIRED)

configure_file(pipeline/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/psmesh/version.h @ONLY)
# The git commit is part of every incremental-run key (pipeline/run_cache.cpp), read at every build (a commit after
# the last configure counts); a tree with uncommitted changes adds the build's own file hash, so that no other build
# reuses a result.
set(PSMESH_GIT_DESCRIBE_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/psmesh/git_describe.h)
add_custom_target(psmesh_git_describe
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_SOURCE_DIR} -DOUT=${PSMESH_GIT_DESCRIBE_HEADER}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/git_describe.cmake
  BYPRODUCTS ${PSMESH_GIT_DESCRIBE_HEADER} VERBATIM)

# psmesh_itk: the only translation units that see ITK headers. ITK 5.2 bundles its own Eigen, which cannot share a
# translation unit with the system Eigen 3.4, so these files convert ITK images to psm::Volume and nothing else does.
add_library(psmesh_itk OBJECT)
psmesh_target_options(psmesh_itk)
# Position-independent: psmesh_lib is linked into the shared library of the C++ API (api/).
set_target_properties(psmesh_itk PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(psmesh_itk PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(psmesh_itk PRIVATE ${ITK_LIBRARIES} nlohmann_json::nlohmann_json ZLIB::ZLIB)

# psmesh_lib: everything the CLI, the tests and the benchmarks link.
add_library(psmesh_lib STATIC)
add_library(psmesh::lib ALIAS psmesh_lib)
psmesh_target_options(psmesh_lib)
set_target_properties(psmesh_lib PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(psmesh_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(psmesh_lib
  PUBLIC nlohmann_json::nlohmann_json Eigen3::Eigen Threads::Threads
  PRIVATE psmesh_itk CGAL::CGAL ${ITK_LIBRARIES} ZLIB::ZLIB TinyGLTF::TinyGLTF draco::draco)
target_include_directories(psmesh_lib SYSTEM PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(psmesh_lib PRIVATE ${CHOLMOD_LIBRARY})
target_include_directories(psmesh_lib SYSTEM PRIVATE ${TETGEN_INCLUDE_DIR})
target_link_libraries(psmesh_lib PRIVATE ${TETGEN_LIBRARY})

add_subdirectory(pipeline)
add_subdirectory(stages)
add_subdirectory(samples)
add_subdirectory(export)
add_subdirectory(simulator_adapters)

# Unity batches for the library, one per folder, of the files that include no CGAL header: each batch parses the
# standard library, nlohmann/json and Eigen once instead of once per file (about half their compile time). The CGAL
# files are the heavy template instantiations; they compile alone. So two files of one folder define no two
# file-scope helpers of one name.
get_target_property(_psmesh_lib_sources psmesh_lib SOURCES)
foreach(_src IN LISTS _psmesh_lib_sources)
  if(NOT IS_ABSOLUTE "${_src}" OR NOT _src MATCHES "[.]cpp$")
    continue()
  endif()
  file(STRINGS "${_src}" _cgal REGEX "^#include <CGAL/" LIMIT_COUNT 1)
  if(NOT _cgal)
    file(RELATIVE_PATH _rel "${CMAKE_CURRENT_SOURCE_DIR}" "${_src}")
    get_filename_component(_group "${_rel}" DIRECTORY)
    set_source_files_properties("${_src}" PROPERTIES UNITY_GROUP "${_group}")
  elseif(PSMESH_SANITIZE)
    # Under the sanitizers (-O1) CGAL's kernel and AABB-tree layers are left as calls; -O2 inlines them and compiles in
    # about the same time: the sanitizer suite's tests took 641 s at -O2 against 882 s at -O1 (one run each).
    set_source_files_properties("${_src}" PROPERTIES COMPILE_OPTIONS -O2)
  endif()
endforeach()
set_target_properties(psmesh_lib PROPERTIES UNITY_BUILD ${PSMESH_UNITY_BUILD} UNITY_BUILD_MODE GROUP)
# The only file that reads the git describe: alone, so that a commit recompiles it and nothing else.
set_source_files_properties(pipeline/run_cache.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
add_dependencies(psmesh_lib psmesh_git_describe)

# The CLI's commands (also linked by the tests, which call them directly) and the executable.
add_library(psmesh_cli_commands STATIC pipeline/cli/commands.cpp pipeline/cli/slicer_module.cpp pipeline/cli/batch.cpp
  pipeline/cli/batch_manifest.cpp pipeline/cli/batch_summary.cpp)
psmesh_target_options(psmesh_cli_commands)
target_link_libraries(psmesh_cli_commands PUBLIC psmesh_lib CLI11::CLI11)
add_executable(psmesh pipeline/cli/main.cpp pipeline/cli/cli.cpp)
psmesh_target_options(psmesh)
target_link_libraries(psmesh PRIVATE psmesh_cli_commands)
set_target_properties(psmesh PROPERTIES EXPORT_NAME cli)

# The C++ API (libpsmesh.so, psmesh/psmesh.h), the install tree and the CMake package (find_package(psmesh)).
add_subdirectory(api)

if(PSMESH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PSMESH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(PSMESH_BUILD_FUZZ)
  enable_testing()
  add_subdirectory(fuzz)
endif()
if(PSMESH_BUILD_TSAN)
  enable_testing()
  add_subdirectory(tests/tsan)
endif()
