#pragma once

namespace rgbdslam {

/// A pose recovered after an unhealthy estimate that no second verified start confirmed (recovery.h): its distance
/// from the motion prior, in metres and radians; zero for any other frame. Nothing ties such a pose to the frames
/// before it by continuity, so the back-end takes it as the frame's extra uncertainty (issue 17: one wrong recovery
/// must not bend a whole loop; SlamBackend::addFrame, BackendOptions::unconfirmed_sigma_scale).
struct UnconfirmedMotion {
  double translation = 0.0;
  double rotation = 0.0;
  bool any() const { return translation > 0.0 || rotation > 0.0; }
};

}  // namespace rgbdslam
