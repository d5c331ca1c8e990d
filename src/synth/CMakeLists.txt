rgbdslam_add_module(synth
  SOURCES texture.cpp scene.cpp scenes.cpp kinect_noise.cpp generator.cpp sequence_writer.cpp synthetic_source.cpp
  DEPS rgbdslam_io)
