# Compile options shared by every target of the project: warnings, -Werror, -march=native and
# sanitizers. Targets opt in with pnp_apply_options(<target>).
add_library(pnp_options INTERFACE)
target_compile_options(pnp_options INTERFACE -Wall -Wextra -Wshadow=local -Wno-unknown-pragmas -Wno-missing-field-initializers)
# Floating-point compares and selects (ReLU and its derivative, clamps, masks) only vectorise
# when they may not trap; we never rely on FP exceptions or errno (PyTorch builds the same way).
target_compile_options(pnp_options INTERFACE -fno-trapping-math -fno-math-errno)
if(PNP_WERROR)
  target_compile_options(pnp_options INTERFACE -Werror)
endif()
if(PNP_NATIVE)
  target_compile_options(pnp_options INTERFACE -march=native)
endif()
if(PNP_SANITIZE)
  string(REPLACE ";" "," _pnp_san "${PNP_SANITIZE}")
  target_compile_options(pnp_options INTERFACE -fsanitize=${_pnp_san} -fno-omit-frame-pointer
                                               -fno-sanitize-recover=all)
  target_link_options(pnp_options INTERFACE -fsanitize=${_pnp_san})
endif()

function(pnp_apply_options target)
  target_link_libraries(${target} PRIVATE pnp_options)
endfunction()
