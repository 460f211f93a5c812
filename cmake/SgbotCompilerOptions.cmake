# Per-target compiler settings: C++17, warnings, optional -Werror.
# No -march=native: Debian's PCL is built without SSE/AVX flags, and mixing Eigen alignment settings
# across that boundary corrupts memory in PCL calls. -O3 is what we ask for instead.
function(sgbot_target_options target)
  target_compile_features(${target} PUBLIC cxx_std_17)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                             $<$<CONFIG:Release>:-O3>)
    if(SGBOT_WERROR)
      target_compile_options(${target} PRIVATE -Werror)
    endif()
  endif()
endfunction()
