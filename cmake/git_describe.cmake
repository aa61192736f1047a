# Writes OUT, a header defining PSMESH_GIT_DESCRIBE (`git describe --always --dirty` of SRC), when its text changed.
# Run at every build (the psmesh_git_describe target), not only at configure time: a commit made after the last
# configure changes the incremental-run keys (pipeline/run_cache.cpp) without a re-configure.
execute_process(COMMAND git describe --always --dirty --abbrev=12 WORKING_DIRECTORY "${SRC}"
                OUTPUT_VARIABLE describe OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT describe)
  set(describe "unknown")
endif()
set(text "#pragma once\n// Generated at every build by cmake/git_describe.cmake.\n#define PSMESH_GIT_DESCRIBE \"${describe}\"\n")
set(old "")
if(EXISTS "${OUT}")
  file(READ "${OUT}" old)
endif()
if(NOT old STREQUAL text)
  file(WRITE "${OUT}" "${text}")
endif()
