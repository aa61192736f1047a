# ctest fixture of the fuzz targets (fuzz/CMakeLists.txt): a fresh copy of one target's corpus in the build folder
# (libFuzzer adds the inputs it finds to the folder it runs on; the source corpus stays as committed) and an empty
# artifacts folder. cmake -DSRC=fuzz/corpus/NAME -DDST=BUILD/fuzz/work/NAME/corpus -DARTIFACTS=... -P copy_corpus.cmake
file(REMOVE_RECURSE ${DST})
file(MAKE_DIRECTORY ${DST} ${ARTIFACTS})
file(GLOB inputs ${SRC}/*)
if(NOT inputs)
  message(FATAL_ERROR "no seed inputs in ${SRC}")
endif()
file(COPY ${inputs} DESTINATION ${DST})
