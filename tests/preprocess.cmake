# Edge-preserving filters, normalised RGB and landmark extraction (src/preprocess; seed 000 Sect. 3.1, 4.1).
rgbdslam_add_test(test_preprocess
  SOURCES test_filters.cpp test_landmarks.cpp
  DEPS rgbdslam::preprocess rgbdslam::io)
