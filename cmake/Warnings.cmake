# Warnings for the project's own targets (third-party headers are included as SYSTEM).
function(rgbdslam_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor)
endfunction()
