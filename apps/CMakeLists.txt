# One command-line binary with subcommands; each subcommand lives in its own cmd_<name>.cpp.
file(GLOB RGBDSLAM_COMMAND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rgbdslam/cmd_*.cpp)
add_executable(rgbdslam rgbdslam/main.cpp ${RGBDSLAM_COMMAND_SOURCES})
target_link_libraries(rgbdslam PRIVATE rgbdslam_report rgbdslam_pipeline rgbdslam_registration rgbdslam_synth rgbdslam_eval rgbdslam_io rgbdslam_core CLI11::CLI11)
target_compile_definitions(rgbdslam PRIVATE RGBDSLAM_VERSION="${PROJECT_VERSION}")
rgbdslam_set_warnings(rgbdslam)
