# Modules, each depending only on those listed before it.
foreach(module core io eval synth preprocess search registration mapping odometry backend pipeline report)
  add_subdirectory(${module})
endforeach()
