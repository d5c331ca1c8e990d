# The Python module `rgbdslam` (pybind11 from Debian's pybind11-dev, for Debian's /usr/bin/python3), built to
# build/python: PYTHONPATH=build/python python3 -c "import rgbdslam". The static libraries it links are
# compiled position-independent for it (CMAKE_POSITION_INDEPENDENT_CODE, set in the top-level CMakeLists.txt).
pybind11_add_module(rgbdslam_python MODULE rgbdslam_module.cpp)
set_target_properties(rgbdslam_python PROPERTIES OUTPUT_NAME rgbdslam LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(rgbdslam_python PRIVATE rgbdslam_pipeline rgbdslam_eval rgbdslam_io rgbdslam_core opencv_imgcodecs)
rgbdslam_set_warnings(rgbdslam_python)
