# The HTML report (src/report): the generator, then the page in headless Chromium (docs/report.md).
rgbdslam_add_test(test_report SOURCES test_report.cpp DEPS rgbdslam::report rgbdslam::backend)

# A default run (synthetic room, 60 frames, every default on) writes report.html; headless Chromium loads it and
# the comparison page of two runs: no console error, no network request, a non-blank 3-D view, working layer
# toggles. Skips (77) without node, chromium or three.js. Screenshots go to build/tests/report_browser/.
add_test(NAME report_browser
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/report_browser.sh $<TARGET_FILE:rgbdslam>
                 ${CMAKE_CURRENT_BINARY_DIR}/report_browser ${RGBDSLAM_THREE_DIR})
set_tests_properties(report_browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
