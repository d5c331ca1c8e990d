# Trajectory I/O (src/io/trajectory.cpp) and the TUM benchmark evaluator (src/eval).
rgbdslam_add_test(test_eval
  SOURCES test_trajectory.cpp test_eval_tum.cpp test_eval_metrics.cpp test_eval_files.cpp
  DEPS rgbdslam::eval)
