#pragma once
// Live RGB-D sensors as streaming FrameSources (seeds 000 and 003 run live from a Kinect):
//   freenect://N     Kinect v1 number N through libfreenect: depth registered to colour, in millimetres, and
//                    640x480 RGB; runs under fakenect (libfreenect-bin) on a recorded dump as well.
//   openni2://[URI]  the first (or the named) OpenNI2 device: Kinect, Xtion, Astra; an .oni file as URI replays it.
// Frames come as the sensor delivers them (distortion, if the camera has any, is removed in the Slam facade);
// timestamps are the host clock (seconds since the epoch) when the pair was complete. Intrinsics: --camera, else
// the device's own (libfreenect's registration data, OpenNI2's field of view), else the Kinect v1 nominal values.
// Without a device: Error "no device found". A build without the package: Error saying which package is missing.
#include <memory>
#include <string>

#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/frame_source.h"

namespace rgbdslam {

struct LiveOptions {
  std::string camera;     ///< preset or camera.yaml overriding the device's intrinsics
  double timeout_s = 5.0; ///< no frame for this long: Error (a live device), end of stream (a recording)
};

bool isFreenectSpec(const std::string& spec);  ///< "freenect://..."
bool isOpenni2Spec(const std::string& spec);   ///< "openni2://..."

std::unique_ptr<FrameSource> openFreenectSource(const std::string& spec, const LiveOptions& options = {});
std::unique_ptr<FrameSource> openOpenni2Source(const std::string& spec, const LiveOptions& options = {});

/// Kinect v1 as the OpenNI driver describes its registered 640x480 image (fx = fy = 525, centre 319.5, 239.5),
/// depth in millimetres: the fallback when neither --camera nor the device gives intrinsics.
SensorConfig kinectV1Nominal();
/// The host clock in seconds since the epoch: live frames are stamped with it when the pair is complete.
double hostSeconds();

/// Writes a fakenect dump (INDEX.txt, d-*.pgm, r-*.ppm, rgbdslam_dump.txt) of `source`, for replaying it through
/// the freenect source under fakenect: depth in millimetres, 16-bit little-endian as libfreenect delivers registered
/// depth (fakenect 0.5 passes the recorded bytes through unchanged), colour RGB. rgbdslam_dump.txt marks the depth
/// as millimetres; a dump without it (fakenect-record's) is read as 11-bit disparity. Record times are the colour stamps,
/// so fakenect replays at the recorded rate. The frames must be 640x480. Returns the number of frames written.
std::size_t writeFakenectDump(FrameSource& source, const std::string& dir, std::size_t max_frames = 0);

}  // namespace rgbdslam
