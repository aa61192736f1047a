# Target-scoped compile options: warnings, -Werror under PSMESH_STRICT, sanitizers under PSMESH_SANITIZE.
function(psmesh_target_options target)
  # -Wno-missing-field-initializers: designated initializers of the options and result structs leave members with
  # default member initializers out on purpose.
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-deprecated-declarations
                                           -Wno-missing-field-initializers)
  if(PSMESH_STRICT)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(PSMESH_SANITIZE)
    # Every UB check halts, except pointer-overflow, which is recoverable so that tests/sanitizers/ubsan.supp can
    # suppress it in ITK's headers (itkConstNeighborhoodIterator offsets a null pointer); halt_on_error=1 in the
    # Makefile still ends the program on any unsuppressed report.
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                             -fno-sanitize-recover=undefined -fsanitize-recover=pointer-overflow)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()
