# libFuzzer targets of everything psmesh parses itself (issue 9), configured with -DPSMESH_BUILD_FUZZ=ON and clang in a
# build folder of their own, and built as the one target psmesh_fuzz_targets (`ninja psmesh_fuzz_targets`, never
# `all`: psmesh_lib and the CLI are not needed here and take 30 minutes with clang on 2 cores):
#
#   CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
#     -DPSMESH_BUILD_FUZZ=ON -DPSMESH_BUILD_TESTS=OFF -DPSMESH_BUILD_BENCH=OFF -DPSMESH_BUILD_DATA_TESTS=OFF
#   ninja -C build-fuzz psmesh_fuzz_targets && ctest --test-dir build-fuzz -L fuzz
#   fuzz/run_fuzz.sh 600                 # the longer run (README.md, "Fuzzing")
#
# The parsers are compiled from source here with -fsanitize=fuzzer-no-link,address,undefined (coverage and
# sanitizers); the gcc-built libpsmesh_lib.a is not linked. The source list is closed under "what these files call"
# (the link fails otherwise). ITK, GDCM, nlohmann_json and zlib are the Debian packages, not instrumented: a bug
# inside them shows as a crash or an over-limit allocation, not as an ASan report at the faulty line.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PSMESH_BUILD_FUZZ needs clang (libFuzzer): CC=clang-14 CXX=clang++-14 cmake ...")
endif()
if(PSMESH_SANITIZE)
  message(FATAL_ERROR "PSMESH_BUILD_FUZZ sets its own sanitizers: configure it without PSMESH_SANITIZE")
endif()

set(PSMESH_FUZZ_COMPILE_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer -g)
set(PSMESH_FUZZ_LINK_FLAGS -fsanitize=fuzzer,address,undefined)

# Parsers without ITK: seeds, parameters and configuration, batch manifests, stage state files, and what they call
# (errors, text helpers, grids, the memory estimate the exam targets' header check uses).
set(PSMESH_FUZZ_CORE_SOURCES
  pipeline/errors.cpp pipeline/isolated.cpp pipeline/text.cpp pipeline/geometry.cpp pipeline/volume.cpp pipeline/seeds.cpp
  pipeline/params.cpp pipeline/config.cpp pipeline/limits.cpp
  pipeline/stage_state.cpp pipeline/stage_state_codec.cpp
  stages/ingest/read_seeds.cpp
  pipeline/cli/batch_manifest.cpp)
list(TRANSFORM PSMESH_FUZZ_CORE_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)
add_library(psmesh_fuzz_core STATIC ${PSMESH_FUZZ_CORE_SOURCES})
psmesh_target_options(psmesh_fuzz_core)
target_compile_options(psmesh_fuzz_core PRIVATE ${PSMESH_FUZZ_COMPILE_FLAGS})
target_include_directories(psmesh_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
# System Eigen stays PRIVATE: it must not reach the ITK translation units (ITK 5.2 bundles its own Eigen).
target_link_libraries(psmesh_fuzz_core PUBLIC nlohmann_json::nlohmann_json ZLIB::ZLIB Threads::Threads
                                       PRIVATE Eigen3::Eigen)

# Debian's ITK headers under clang: the top level force-includes PSMESH_ITK_CLANG_SHIM (cmake/PsmeshItkClangShim.cmake).

# The ITK/GDCM readers (NIfTI, NRRD, MetaImage, DICOM): translation units that see ITK headers and no system Eigen,
# as psmesh_itk at the top level.
add_library(psmesh_fuzz_itk STATIC
  ${PROJECT_SOURCE_DIR}/stages/ingest/read_image_file.cpp ${PROJECT_SOURCE_DIR}/stages/ingest/read_metaimage.cpp
  ${PROJECT_SOURCE_DIR}/stages/ingest/read_dicom.cpp)
psmesh_target_options(psmesh_fuzz_itk)
target_compile_options(psmesh_fuzz_itk PRIVATE ${PSMESH_FUZZ_COMPILE_FLAGS})
target_include_directories(psmesh_fuzz_itk PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(psmesh_fuzz_itk PRIVATE ${ITK_LIBRARIES} ZLIB::ZLIB PUBLIC psmesh_fuzz_core)

# One executable per entry point: fuzz_<name> from fuzz_<name>.cpp.
set(PSMESH_FUZZ_TARGETS seeds_markups seeds_csv seed_arg config batch_manifest stage_state
    exam_nifti exam_nrrd exam_mha exam_dicom)
set(PSMESH_FUZZ_ITK_TARGETS exam_nifti exam_nrrd exam_mha exam_dicom)
add_custom_target(psmesh_fuzz_targets)
# libFuzzer dictionaries (fuzz/dict/): the keywords of each format; run_fuzz.sh uses the same mapping.
set(PSMESH_FUZZ_DICT_seeds_markups seeds)
set(PSMESH_FUZZ_DICT_seeds_csv seeds)
set(PSMESH_FUZZ_DICT_seed_arg seeds)
set(PSMESH_FUZZ_DICT_config config)
set(PSMESH_FUZZ_DICT_batch_manifest config)
set(PSMESH_FUZZ_DICT_exam_nifti nifti)
set(PSMESH_FUZZ_DICT_exam_nrrd nrrd)
set(PSMESH_FUZZ_DICT_exam_mha mha)
set(PSMESH_FUZZ_DICT_exam_dicom dicom)

# ctest: per target, a short run (5 s) on a copy of its corpus in the build folder (the source corpus is never
# written), and a replay of every file of fuzz/regressions/<name>/ (each input run once). Label "fuzz".
set(PSMESH_FUZZ_LIMITS -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=10)
set(PSMESH_FUZZ_WORK ${CMAKE_CURRENT_BINARY_DIR}/work)
# Third-party leaks on error paths (ITK's NrrdIO, MetaIO) are suppressed: fuzz/lsan.supp.
set(PSMESH_FUZZ_ENV "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0"
    "UBSAN_OPTIONS=print_stacktrace=1")

foreach(name IN LISTS PSMESH_FUZZ_TARGETS)
  set(target fuzz_${name})
  add_executable(${target} ${target}.cpp)
  target_compile_options(${target} PRIVATE ${PSMESH_FUZZ_COMPILE_FLAGS} -Wall -Wextra)
  target_link_options(${target} PRIVATE ${PSMESH_FUZZ_LINK_FLAGS})
  if(name IN_LIST PSMESH_FUZZ_ITK_TARGETS)
    target_link_libraries(${target} PRIVATE psmesh_fuzz_itk)
  else()
    target_link_libraries(${target} PRIVATE psmesh_fuzz_core Eigen3::Eigen)
  endif()
  add_dependencies(psmesh_fuzz_targets ${target})

  set(dict)
  if(PSMESH_FUZZ_DICT_${name})
    set(dict -dict=${CMAKE_CURRENT_SOURCE_DIR}/dict/${PSMESH_FUZZ_DICT_${name}}.dict)
  endif()
  set(corpus ${PSMESH_FUZZ_WORK}/${name}/corpus)
  set(artifacts ${PSMESH_FUZZ_WORK}/${name}/artifacts)
  add_test(NAME ${target}_corpus
           COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} -DDST=${corpus}
                   -DARTIFACTS=${artifacts} -P ${CMAKE_CURRENT_SOURCE_DIR}/copy_corpus.cmake)
  set_tests_properties(${target}_corpus PROPERTIES FIXTURES_SETUP ${target}_corpus LABELS fuzz)
  add_test(NAME ${target}_short
           COMMAND ${target} -max_total_time=5 ${PSMESH_FUZZ_LIMITS} -artifact_prefix=${artifacts}/
                   ${dict} -print_final_stats=1 ${corpus}
           WORKING_DIRECTORY ${PSMESH_FUZZ_WORK}/${name})
  set_tests_properties(${target}_short PROPERTIES FIXTURES_REQUIRED ${target}_corpus LABELS fuzz TIMEOUT 120
                                                   ENVIRONMENT "${PSMESH_FUZZ_ENV}")

  file(GLOB regressions CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name}/*)
  if(regressions)
    add_test(NAME ${target}_regressions
             COMMAND ${target} ${PSMESH_FUZZ_LIMITS} -artifact_prefix=${artifacts}/ ${regressions}
             WORKING_DIRECTORY ${PSMESH_FUZZ_WORK}/${name})
    set_tests_properties(${target}_regressions PROPERTIES FIXTURES_REQUIRED ${target}_corpus LABELS fuzz
                                                          TIMEOUT 120 ENVIRONMENT "${PSMESH_FUZZ_ENV}")
  endif()
endforeach()
