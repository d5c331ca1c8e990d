# Modules, each depending only on those listed before it.
foreach(module core io eval synth preprocess odometry pipeline)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
