rgbdslam_add_test(test_synth
  SOURCES test_synth_render.cpp test_synth_noise.cpp test_synth_sequence.cpp test_synth_mover.cpp test_synth_source.cpp
  DEPS rgbdslam::synth)
