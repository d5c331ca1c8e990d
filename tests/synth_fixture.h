#pragma once
// Shared set-ups of the tests that track synthetic sequences (synth::Generator) end to end.
#include <gtest/gtest.h>

#include "rgbdslam/core/se3.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::test {

/// Seed 000 Fig. 1's flat textured wall: noiseless, hand-held at 10 frames per second, so the in-plane motion
/// between frames is ~1 cm and geometry alone constrains only three of the six degrees of freedom.
inline synth::SynthOptions posterWall() {
  synth::SynthOptions so;
  so.scene = "poster";
  so.trajectory = "handheld";
  so.frames = 16;
  so.fps = 10;
  so.noise = "none";
  return so;
}

/// Every frame of `gen` through a tracker made from `config`; counts the frames reported as not tracked.
inline Trajectory trackAll(const synth::Generator& gen, const TrackerConfig& config, int* failures = nullptr) {
  auto tracker = makeTracker(config, gen.sensor().camera);
  Trajectory est;
  for (int k = 0; k < gen.frames(); ++k) {
    const TrackingResult r = trackAndCommit(*tracker, gen.render(k));
    EXPECT_TRUE(se3::isValid(r.T_world_cam, 1e-6)) << "frame " << k;
    if (failures && !r.tracked) ++*failures;
    est.push_back({gen.timestamp(k), r.T_world_cam});
  }
  return est;
}

}  // namespace rgbdslam::test
