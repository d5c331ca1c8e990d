#pragma once
// floor() to int without a libm call (the build does not assume SSE4.1, so std::floor is not one instruction).

namespace rgbdslam {

/// floor(x) as an int; exact for |x| within the int range (image and voxel coordinates).
inline int fastFloor(float x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<float>(i));
}

}  // namespace rgbdslam
