# The Python module (python/): pytest under Debian's /usr/bin/python3 with PYTHONPATH=build/python.
# Skipped (77) with the reason when the module is not built (no pybind11) or numpy / pytest are missing.
if(TARGET rgbdslam_python)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy, pytest" RESULT_VARIABLE rgbdslam_py_deps
                  OUTPUT_QUIET ERROR_QUIET)
  if(rgbdslam_py_deps EQUAL 0)
    add_test(NAME python_module
             COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/python/tests)
    set_tests_properties(python_module PROPERTIES
      ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;RGBDSLAM_BIN=$<TARGET_FILE:rgbdslam>;RGBDSLAM_DATA_DIR=${RGBDSLAM_DATA_DIR}"
      TIMEOUT 900)
  else()
    add_test(NAME python_module COMMAND sh -c "echo 'SKIP: numpy or pytest missing for ${Python_EXECUTABLE} (python3-numpy, python3-pytest)'; exit 77")
    set_tests_properties(python_module PROPERTIES SKIP_RETURN_CODE 77)
  endif()
else()
  add_test(NAME python_module COMMAND sh -c "echo 'SKIP: the Python module is not built (pybind11-dev missing or RGBDSLAM_PYTHON=OFF)'; exit 77")
  set_tests_properties(python_module PROPERTIES SKIP_RETURN_CODE 77)
endif()
