// writeSequence lives apart from the generator so that code rendering in memory does not link the image codecs.
#include <fmt/format.h>

#include <atomic>
#include <filesystem>
#include <fstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::synth {
namespace {

namespace fs = std::filesystem;

std::string stampName(double stamp) { return fmt::format("{:.6f}", stamp); }

}  // namespace

void writeSequence(const SynthOptions& options, const std::string& out_dir) {
  const Generator generator(options);  // validates the options before anything is created
  const fs::path root(out_dir);
  for (const fs::path& dir : {root, root / "rgb", root / "depth"}) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec || !fs::is_directory(dir)) fail("synth: cannot create folder {}: {}", dir.string(), ec ? ec.message() : "not a folder");
  }

  const int n = generator.frames();
  // Refuse up front what cannot fit: a frame's two PNGs take at least ~200 KB (measured 0.4-0.9 MB for the
  // built-in scenes), so a sequence needing more than the free space would only fill the disk.
  {
    std::error_code ec;
    const fs::space_info space = fs::space(root, ec);
    const std::uintmax_t needed = std::uintmax_t(n) * (200u << 10);
    if (!ec && space.available < needed)
      fail("synth: {} frames need at least {} MiB, but {} has {} MiB free", n, needed >> 20, out_dir,
           space.available >> 20);
  }
  const std::string what = fmt::format("rgbdslam synth: scene {}, trajectory {}, {} frames, seed {}, noise {}, fps {}",
                                       options.scene, options.trajectory, n, options.seed, options.noise, options.fps);
  // Frames are independent: render and encode them in parallel (each render is itself parallel over rows).
  parallelFor(0, n, [&](int k) {
    const RgbdFrame frame = generator.render(k);
    const std::string name = stampName(frame.timestamp) + ".png";
    writeColour((root / "rgb" / name).string(), frame.colour);
    writeDepth((root / "depth" / name).string(), frame.depth, generator.sensor().depth.scale);
  });

  std::string rgb = "# colour images\n# " + what + "\n# timestamp filename\n";
  std::string depth = "# depth maps\n# " + what + "\n# timestamp filename\n";
  std::string associations;
  for (int k = 0; k < n; ++k) {
    const std::string stamp = stampName(generator.timestamp(k));
    rgb += fmt::format("{} rgb/{}.png\n", stamp, stamp);
    depth += fmt::format("{} depth/{}.png\n", stamp, stamp);
    associations += fmt::format("{} rgb/{}.png {} depth/{}.png\n", stamp, stamp, stamp, stamp);
  }
  writeFileAtomic((root / "rgb.txt").string(), rgb);
  writeFileAtomic((root / "depth.txt").string(), depth);
  writeFileAtomic((root / "associations.txt").string(), associations);
  writeTumTrajectory((root / "groundtruth.txt").string(), generator.groundTruth(), what);
  writeCameraYaml((root / "camera.yaml").string(), generator.sensor());
}

}  // namespace rgbdslam::synth
