#include "rgbdslam/pipeline/odometry_pipeline.h"

#include <spdlog/spdlog.h>

#if defined(__GLIBC__)
#include <malloc.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>
#endif
#include <tbb/version.h>

#include <Eigen/Core>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <chrono>
#include <mutex>
#include <thread>
#include <opencv2/core/version.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/simd.h"
#include "rgbdslam/core/thread_priority.h"
#include "rgbdslam/eval/tum_tools.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/mapping/voxel_memory.h"
#include "rgbdslam/backend/bounded_queue.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/masking_tracker.h"
#include "rgbdslam/pipeline/run_reporter.h"
#include "rgbdslam/pipeline/slam.h"
#include "rgbdslam/pipeline/slam_backend_runner.h"
#include "rgbdslam/pipeline/source_factory.h"
#include "rgbdslam/synth/generator.h"
#include "rgbdslam/synth/synthetic_source.h"
#include "map_outputs.h"
#include "rgbdslam/core/interrupt.h"

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

/// The end of a run (back-end finish, meshes, clouds, PLY files) allocates a few large buffers once. Give the
/// allocator's free pages back to the system, and (first call) serve allocations of 1 MiB and more from their
/// own mappings from now on, so that a freed mesh or cloud returns its memory instead of fragmenting the heap
/// (the frame loop, which reuses its buffers, is done by then). glibc only.
void releaseFreedMemory(bool end_of_frames) {
#if defined(__GLIBC__)
  if (end_of_frames) mallopt(M_MMAP_THRESHOLD, 1 << 20);
  malloc_trim(0);
#else
  (void)end_of_frames;
#endif
}

/// Heap bytes per pixel of the camera that the frame loop touches (the frame's and the model's pyramids, the ray
/// cast, decoded and undistorted images: 48 MB sufficed for VGA here) plus what a recovery adds on top (the
/// hypothesis grid's two frames, ~17 MB for VGA: 4 k page faults, 28 ms, in the first recovered frame of
/// tum_fr1_rpy_100): 256 B/px gives 75 MB.
constexpr std::size_t kPrefaultBytesPerPixel = 256;

/// How far a recorded sequence's reader may decode ahead of tracking. A decoded frame holds 7 B/px (float depth,
/// RGB8 colour): 2.1 MB for VGA, for which the budget below allows the most, 8 frames. With 4, the loop waited
/// for the reader 7-132 ms of its ~1 s on tum_fr1_rpy_100 (2 cores, AMD EPYC), mostly in frames 8-31, where
/// frames are cheap and decoding gets little of the cores; the queue filled in the costlier frames now carries
/// them (wait median 15 -> 0.2 ms over 7 runs, 12 frames no better than 8 for 8 MB more; docs/mapping.md
/// "Fifteenth round").
constexpr std::size_t kDecodedBytesPerPixel = sizeof(float) + 3;
constexpr std::size_t kReadAheadBytes = std::size_t(32) << 20;
constexpr std::size_t kMaxReadAheadFrames = 8;

/// One malloc arena for the whole run (glibc only). The reader thread decodes each frame into buffers that the
/// frame loop frees: with glibc's default per-thread arenas the freed blocks pile up in the reader's and the
/// back-end's arenas, ~30 MB more resident on a 789-frame run (issue 13, bounded memory). The frame loop's hot
/// paths reuse their buffers, so one arena costs no measurable time.
void useOneMallocArena() {
#if defined(__GLIBC__)
  mallopt(M_ARENA_MAX, 1);
#endif
}

nlohmann::json versions() {
  return {{"rgbdslam", RGBDSLAM_VERSION_STRING},
          {"compiler", __VERSION__},
          {"eigen", fmt::format("{}.{}.{}", EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION)},
          {"opencv", CV_VERSION},
          {"png_inflate", pngInflater()},
          {"tbb", fmt::format("{}.{}", TBB_VERSION_MAJOR, TBB_VERSION_MINOR)}};
}

/// ATE and RPE against the ground truth, the SVG plots, into report and summary.
void evaluateRun(const Trajectory& ground_truth, RunSummary& summary, const RunOptions& options, nlohmann::json& report) {
  // ATE and RPE are independent: a sequence shorter than the RPE interval still gets its ATE.
  try {
    const AteResult ate = computeAte(ground_truth, summary.trajectory);
    report["ate"] = toJson(ate, RpeResult{}).at("ate");
    summary.ate_rmse = ate.error.rmse;
    RpeResult rpe;
    try {
      RpeOptions rpe_options;
      rpe_options.delta = options.rpe_delta;
      rpe = computeRpe(ground_truth, summary.trajectory, rpe_options);
      report["rpe"] = toJson(ate, rpe).at("rpe");
      report["rpe"]["delta_s"] = options.rpe_delta;
      summary.rpe_trans_rmse = rpe.trans.rmse;
      summary.rpe_rot_deg_rmse = rpe.rot_deg.rmse;
    } catch (const Error& e) {
      spdlog::warn("no RPE: {}", e.what());
      report["rpe_error"] = e.what();
    }
    const std::string plot_traj = (fs::path(options.out) / "trajectory.svg").string();
    const std::string plot_err = (fs::path(options.out) / "errors.svg").string();
    writeTrajectoryPlotSvg(plot_traj, ate);
    writeErrorPlotSvg(plot_err, ate, rpe);
    report["outputs"]["plots"] = {plot_traj, plot_err};
    spdlog::info("ATE rmse {:.4f} m over {} poses{}; median {:.1f} ms/frame", ate.error.rmse, ate.pairs,
                 rpe.pairs ? fmt::format("; RPE ({:g} s) {:.4f} m, {:.3f} deg", options.rpe_delta, rpe.trans.rmse,
                                         rpe.rot_deg.rmse)
                           : std::string(),
                 summary.median_ms_per_frame);
  } catch (const Error& e) {
    spdlog::warn("evaluation against ground truth failed: {}", e.what());
    report["evaluation_error"] = e.what();
  }
}

/// Frames read ahead of tracking on a reader thread (image decoding off the tracking thread), through a bounded
/// queue; in real-time mode frames are released at their timestamps and the ones still queued when a newer one is
/// due are dropped, as a live camera would.
///
/// With `yield_to_tracking` (recorded sources outside real-time mode, where frames must come as a camera's would)
/// the thread runs at the lowest priority (nice 19, and SCHED_IDLE while the queue is nearly full): on a machine
/// with as many busy threads as cores, decoding then takes the cores' idle moments instead of a share of every stage. On 2 cores (fr1/rpy) the tracking thread's
/// stages were ~25 % slower while the reader decoded beside them (mapping.md, sixth round). The queue keeps frames
/// ready while the cores have room for both; when they have not, the loop waits (run.json timing.reader_wait_s).
class FrameReader {
 public:
  struct Item {
    std::size_t index = 0;
    std::optional<RgbdFrame> frame;  ///< empty: unreadable (error says why)
    std::string error;
    bool fatal = false;  ///< not a skippable frame error: the run stops
    double io_ms = 0;
  };
  /// Streams at most n frames of `source` (n = 0: until it ends).
  FrameReader(FrameSource& source, std::size_t n, std::size_t capacity, bool yield_to_tracking)
      : source_(source), n_(n), yield_(yield_to_tracking), queue_(capacity), thread_([this] { run(); }) {}
  ~FrameReader() {
    queue_.close();
    thread_.join();
  }
  std::optional<Item> next() {
    std::optional<Item> item = queue_.pop();
    // The reader switches itself to SCHED_IDLE while the queue is nearly full, and back only between frames: a
    // reader that went idle and is then starved in the middle of a frame (both cores busy with the loop and the
    // back-end) would let the queue drain and the loop wait for it (20-100 ms at a time, 1.75 s over a 789-frame
    // run). So the loop hands it its nice-19 priority back as soon as the queue runs low.
    if (yield_ && queue_.size() + 2 <= queue_.capacity()) setIdle(false);
    return item;
  }

 private:
  /// The reader's scheduling: SCHED_IDLE, or SCHED_OTHER at nice 19 (Linux, per thread; lowering one's own
  /// priority, or a SCHED_IDLE thread's return to SCHED_OTHER at nice 19, needs no privilege). Called by both
  /// threads; a failure only costs speed.
  void setIdle(bool idle) {
#if defined(__linux__) && defined(__GLIBC__)
    const std::lock_guard lock(priority_mutex_);
    if (idle == idle_ || reader_tid_ == 0) return;
    sched_param none{};
    if (pthread_setschedparam(reader_thread_, idle ? SCHED_IDLE : SCHED_OTHER, &none) != 0) return;
    idle_ = idle;
    if (!idle) setpriority(PRIO_PROCESS, static_cast<id_t>(reader_tid_), 19);  // the change reset it to 0
#else
    (void)idle;
#endif
  }

  void run() {
#if defined(__linux__) && defined(__GLIBC__)
    if (yield_) {
      const std::lock_guard lock(priority_mutex_);
      reader_tid_ = gettid();
      reader_thread_ = pthread_self();
      if (!niceThisThread(19)) spdlog::debug("the frame reader keeps its priority: {}", std::strerror(errno));
    }
#endif
    for (std::size_t i = 0; n_ == 0 || i < n_; ++i) {
      // While the queue is nearly full, tracking has frames for a while: the reader then decodes only on a core
      // nothing else wants (SCHED_IDLE), not beside the stages. Even at nice 19 a running reader holds its core
      // until the scheduler preempts it, which made the undistortion and preprocessing of ~half the frames on 2
      // cores take one core's time (0.7 -> 1.2 and 1.65 -> 2.2 ms on tum_fr1_rpy_100). Otherwise it decodes at
      // nice 19, so that tracking does not wait for it: idle whenever a frame is queued cost ~3 % of the
      // wall-clock rate, frames decoded while the tracker waited (docs/mapping.md).
      if (yield_) setIdle(queue_.size() + 1 >= queue_.capacity());
      Item item;
      item.index = i;
      Timer t;
      try {
        item.frame = source_.next();  // a live sensor or a bag streams; a folder loads frame i
        if (!item.frame) break;         // the end of the sequence
      } catch (const Error& e) {
        item.error = e.what();
      } catch (const std::exception& e) {
        item.error = fmt::format("frame {}: {}", i, e.what());
        item.fatal = true;
      }
      item.io_ms = t.elapsedMs();
      if (!queue_.push(std::move(item))) return;  // closed: the run is over
    }
    queue_.close();
  }
  FrameSource& source_;
  std::size_t n_;
  bool yield_;
  BoundedQueue<Item> queue_;
  std::mutex priority_mutex_;
#if defined(__linux__) && defined(__GLIBC__)
  pid_t reader_tid_ = 0;       ///< set by the reader thread itself (guarded by priority_mutex_), as is
  pthread_t reader_thread_{};  ///< its handle (thread_'s may not be stored yet when the thread starts)
  bool idle_ = false;          ///< SCHED_IDLE now (guarded by priority_mutex_)
#endif
  std::thread thread_;    ///< last: started once the members above exist
};

}  // namespace

std::size_t frameHeapPrefaultBytes(const RunOptions& options, int width, int height) {
  if (options.prefault_mb >= 0) return std::size_t(options.prefault_mb) << 20;
  return kPrefaultBytesPerPixel * std::size_t(std::max(0, width)) * std::size_t(std::max(0, height));
}

std::size_t readAheadFrames(int width, int height) {
  const std::size_t frame_bytes = std::size_t(std::max(1, width)) * std::size_t(std::max(1, height)) * kDecodedBytesPerPixel;
  return std::clamp<std::size_t>(kReadAheadBytes / frame_bytes, 4, kMaxReadAheadFrames);
}

std::size_t voxelPrefaultBytes(const RunOptions& options) {
  if (options.prefault_voxel_mb >= 0) return std::size_t(options.prefault_voxel_mb) << 20;
  const double budget_mb = options.tracker.mapping.volume.memory_budget_mb;
  const double mb = budget_mb > 0.0 ? std::min(3.0 * budget_mb, 4096.0) : 64.0;
  return std::size_t(std::ceil(mb)) << 20;
}

// The first frames allocate tens of MB of new images; each first touch of a page is a page fault, ~13 us apiece on this
// project's virtual machines, which made frame 0 take 106 ms and frame 1's preprocessing 43 ms instead of ~5
// (issue 13: the wall-clock rate of the loop). Real-time practice is to fault the heap in at start-up: the
// chunks below come from the heap (below the mmap threshold set here), and freed they stay in it (the trim
// threshold), so the first frames' allocations land on pages that are already resident. Peak RSS does not grow:
// the loop uses more than this anyway, and releaseFreedMemory() trims at the end of the frames.
double prefaultFrameHeap(std::size_t bytes) {
  const Timer timer;
#if defined(__GLIBC__)
  if (bytes == 0) return 0.0;
  constexpr std::size_t kChunk = std::size_t(8) << 20;
  mallopt(M_MMAP_THRESHOLD, int(4 * kChunk));  // frame images (a few MB each) come from the heap and are reused
  mallopt(M_TRIM_THRESHOLD, int(std::min<std::size_t>(bytes + 4 * kChunk, std::size_t(1) << 30)));
  std::vector<void*> chunks;
  for (std::size_t done = 0; done < bytes; done += kChunk) {
    void* chunk = std::malloc(kChunk);
    if (!chunk) break;
    std::memset(chunk, 1, kChunk);  // not 0: malloc + memset(0) may become a calloc that touches nothing
    asm volatile("" : : "r"(chunk) : "memory");  // the stores must happen: nothing reads them
    chunks.push_back(chunk);
  }
  for (void* chunk : chunks) std::free(chunk);
#else
  (void)bytes;
#endif
  return timer.elapsedMs();
}

RunSummary runOdometry(const RunOptions& options) {
  useOneMallocArena();
  // issue 15: SIGINT / SIGTERM end the loop after the frame in hand; the outputs below are still written. The
  // guard goes up first, so a signal during set-up (opening the source, building the pipeline) ends the run with
  // an "interrupted" run.json too, rather than the default action's silent death.
  clearInterrupt();
  const InterruptGuard interrupt_guard;
  RunSummary summary;
  nlohmann::json& report = summary.report;
  report["status"] = "running";
  report["versions"] = versions();
  report["simd"] = simd::simdReport();  // CPU model, the instruction sets this build runs, what each kernel ran
  report["config"] = configToJson(options);

  std::error_code ec;
  fs::create_directories(options.out, ec);
  if (ec) fail("cannot create output folder {}: {}", options.out, ec.message());

  const std::unique_ptr<FrameSource> source = openFrameSource(options, report);
  FrameSource& dataset = *source;
  const std::string& folder = dataset.name();
  const SensorConfig& sensor = dataset.sensor();
  Slam slam(sensor, slamOptions(options));
  report["dataset"] = {{"folder", folder},
                       {"frames_available", dataset.knownSize() ? nlohmann::json(*dataset.knownSize()) : nlohmann::json()},
                       {"camera_source", dataset.sensorSource()},
                       {"camera",
                        {{"name", sensor.name},
                         {"width", sensor.camera.width},
                         {"height", sensor.camera.height},
                         {"fx", sensor.camera.fx},
                         {"fy", sensor.camera.fy},
                         {"cx", sensor.camera.cx},
                         {"cy", sensor.camera.cy},
                         {"undistorted", slam.undistorts()},
                         {"depth_scale", sensor.depth.scale},
                         {"colour_registered", sensor.colour_registered}}}};
  if (slam.photometricDisabled())
    report["photometric_term"] = "off: colour not registered to depth";
  report["tracker"] = slam.trackerName();
  // 0 = until a streaming source ends.
  const std::optional<std::size_t> available = dataset.knownSize();
  const std::size_t n = options.max_frames > 0 ? std::min<std::size_t>(available.value_or(options.max_frames), options.max_frames)
                                                 : available.value_or(0);
  spdlog::info("{}: {} frames, camera {} ({}), tracker {}", folder, n, sensor.name, dataset.sensorSource(),
               slam.trackerName());

  RunReporter reporter;
  const FrameToModelTracker* mapper = slam.mapper();
  const std::string trajectory_path = (fs::path(options.out) / "trajectory.txt").string();
  const std::string header = fmt::format("rgbdslam {} tracker {} on {}", RGBDSLAM_VERSION_STRING, slam.trackerName(),
                                         folder);
  // A recorded sequence's reader starts here, before the memory below is faulted in (~0.2 s on one core of this
  // project's machines): the first frames are decoded by the time the loop starts instead of while it waits for
  // them (frame 0 waited ~5 ms on tum_fr1_rpy_100). A live sensor's (and --realtime's) starts with the loop, so
  // that its first frames are not stale.
  const bool recorded = !options.realtime && dataset.knownSize().has_value();
  std::optional<FrameReader> reader;
  if (recorded) reader.emplace(dataset, n, readAheadFrames(sensor.camera.width, sensor.camera.height), /*yield_to_tracking=*/true);
  // Issue 13 (real time): the frame loop's working memory is faulted in before the first frame.
  const std::size_t prefault_bytes = frameHeapPrefaultBytes(options, sensor.camera.width, sensor.camera.height);
  const double prefault_ms = prefaultFrameHeap(prefault_bytes);
  // The same for the voxel blocks: the volumes grow in the frame loop by 2 MiB regions, ~3 ms of first-touch
  // faults each on memory the machine has not used before (issue 13; docs/mapping.md "Fifth round").
  const std::size_t voxel_prefault_bytes = voxelPrefaultBytes(options);
  const double voxel_prefault_ms = voxel_prefault_bytes > 0 ? prefaultVoxelMemory(voxel_prefault_bytes) : 0.0;
  report["memory_prefault"] = {{"mb", double(prefault_bytes) / 1048576.0},
                               {"ms", prefault_ms},
                               {"voxel_mb", double(voxel_prefault_bytes) / 1048576.0},
                               {"voxel_ms", voxel_prefault_ms}};
  Timer wall, progress_timer;
  std::optional<double> first_stamp;  ///< real-time mode: the sequence clock starts at the first frame
  std::string error;
  try {
    // A live sensor (no known size) or --realtime is read at the normal priority, so that its frames are taken as
    // they come (a recorded sequence's reader started above).
    if (!reader) reader.emplace(dataset, n, options.realtime ? 2 : 4, /*yield_to_tracking=*/false);
    for (;;) {
      Timer wait;
      std::optional<FrameReader::Item> item = reader->next();
      reporter.waited(wait.elapsedMs());
      if (!item) break;
      if (interruptRequested()) break;  // issue 15
      if (item->fatal) fail("{}", item->error);
      if (!item->frame) {
        if (!options.skip_bad_frames) fail("{}", item->error);
        spdlog::warn("skipping frame {}: {}", item->index, item->error);
        reporter.skipped(item->index, item->error);
        ++summary.skipped;
        continue;
      }
      reporter.io(item->io_ms);
      if (options.realtime) {
        // Play the sequence like a live camera: a frame older than the sequence clock is dropped.
        const double stamp = item->frame->timestamp;
        if (!first_stamp) first_stamp = stamp;
        const double due_s = stamp - *first_stamp, now_s = wall.elapsedMs() / 1000.0;
        if (now_s > due_s + options.realtime_slack) {
          reporter.dropped(item->index, stamp, now_s - due_s);
          continue;
        }
        if (now_s < due_s) std::this_thread::sleep_for(std::chrono::duration<double>(due_s - now_s));
      }
      const FrameResult r = slam.process(std::move(*item->frame));
      reporter.frame(r, mapper ? mapper->volume().stats().ram_bytes / 1048576.0 : -1.0);
      if (!options.quiet && (progress_timer.elapsedMs() > 2000.0 || r.index + 1 == n)) {
        progress_timer.reset();
        const double fps = (r.index + 1) / (wall.elapsedMs() / 1000.0);
        spdlog::info("frame {}/{}  {:.1f} frames/s", item->index + 1, n, fps);
      }
    }
  } catch (const Error& e) {
    error = e.what();
  }
  const double loop_s = wall.elapsedMs() / 1000.0;
  reader.reset();  // stops reading ahead (a loop that ended early) before the outputs are built
  reporter.endOfFrames(mapper ? mapper->volume().stats().ram_bytes / 1048576.0 : -1.0);
  const double peak_rss_frames_mb = peakRssMb();  // before the back-end's finish and the map outputs
  releaseFreedMemory(true);
  releaseVoxelMemory();  // the maps' outputs need heap, not voxels: what the volumes free from here on is unmapped
  // issue 15: the trajectory (primary) is written first; a secondary output failing (disk full) is recorded and
  // the run fails, but run.json is still written below.
  auto secondary = [&](const char* what, auto&& write) {
    try {
      write();
    } catch (const Error& e) {
      report["output_errors"].push_back(fmt::format("{}: {}", what, e.what()));
      if (error.empty()) error = fmt::format("writing the {} failed: {}", what, e.what());
    }
  };
  // Issue 13 (bounded memory): the tracker's world volume is written first (its mesh, and views at the odometry
  // poses, the frame it was built in) and, when the back-end builds the run's map from its sub-maps, let go of
  // before that: the two maps are never in memory together.
  const bool tracker_map = mapper && !slam.tracksSubmap();
  if (tracker_map && error.empty()) secondary("map outputs", [&] {
    writeMapOutputs(mapper->volume(), false, slam.backendEnabled() ? "odometry_mesh.ply" : "mesh.ply",
                    options.tracker.mapping, slam.odometry(), sensor.camera, options.out, report);
  });
  if (tracker_map && slam.backendEnabled()) slam.releaseTrackerMap();
  releaseFreedMemory(false);
  const SlamResult& result = slam.finish();
  summary.trajectory = result.trajectory;
  summary.frames = summary.trajectory.size();
  summary.tracking_failures = reporter.trackingFailures();
  if (!summary.trajectory.empty()) writeTumTrajectory(trajectory_path, summary.trajectory, header);
  report["outputs"]["trajectory"] = trajectory_path;
  if (result.backend && error.empty()) secondary("back-end outputs", [&] {
    SlamBackendRunner::writeOutputs(*result.backend, result.odometry, options.tracker.mapping.write_mesh, options.out,
                                    dataset.groundTruth(), options.rpe_delta, report);
    if (result.trajectory.size() != result.odometry.size())
      report["backend"]["warning"] = "the back-end's trajectory has a different length; trajectory.txt holds the odometry";
    report["outputs"]["backend"] = report["backend"]["outputs"];
  });
  if (result.backend && report["outputs"].contains("odometry_mesh")) {
    const nlohmann::json& backend_outputs = report["backend"]["outputs"];
    if (backend_outputs.contains("mesh")) {
      report["outputs"]["mesh"] = backend_outputs["mesh"];
    } else {
      // The back-end wrote no mesh (point-cloud sub-maps, or it failed): the tracker's is the run's mesh.ply.
      const std::string mesh_path = (fs::path(options.out) / "mesh.ply").string();
      secondary("map outputs", [&] {
        std::error_code rename_error;
        fs::rename(report["outputs"]["odometry_mesh"].get<std::string>(), mesh_path, rename_error);
        if (rename_error) fail("cannot rename the mesh to {}: {}", mesh_path, rename_error.message());
        report["outputs"]["mesh"] = mesh_path;
        report["outputs"].erase("odometry_mesh");
      });
    }
  }
  reporter.write(report, summary.frames, loop_s);
  summary.median_ms_per_frame = report["timing"]["median_ms_per_frame"].get<double>();
  if (synth::isSyntheticSpec(options.dataset) && !options.synthetic_write && dataset.groundTruth()) {
    // Rendered in memory: the exact ground truth goes next to the trajectory, for `rgbdslam eval`.
    const std::string groundtruth_path = (fs::path(options.out) / "groundtruth.txt").string();
    writeTumTrajectory(groundtruth_path, *dataset.groundTruth(), "ground truth of " + folder);
    report["outputs"]["groundtruth"] = groundtruth_path;
  }
  // With tracksSubmap() the map is the back-end's sub-maps fused: views and statistics from that volume.
  const TsdfVolume* fused_map =
      mapper && slam.tracksSubmap() && result.backend && result.backend->fused_volume ? result.backend->fused_volume.get()
                                                                                      : nullptr;
  if (fused_map && error.empty()) secondary("map outputs", [&] {
    writeMapOutputs(*fused_map, true, "", options.tracker.mapping, summary.trajectory, sensor.camera, options.out,
                    report);
  });
  // Whole process (images, tracker, map, back-end, outputs); the map's own RAM is in report["map"].
  // VmHWM is not monotonic when pages leave without an unmap (malloc_trim's madvise, with the pre-faulted heap):
  // the peak is the larger of the two readings.
  report["memory"] = {{"peak_rss_mb", std::max(peakRssMb(), peak_rss_frames_mb)},
                      {"peak_rss_mb_frames", peak_rss_frames_mb},
                      {"samples", reporter.rssSamples()},
                      {"note", "peak_rss_mb: whole process, mesh and back-end outputs included; peak_rss_mb_frames: "
                               "at the end of the frame loop; samples: current RSS, malloc's bytes in use and the TSDF's RAM "
                               "every 250 frames"}};
  if (const MaskingTracker* masking = slam.masking()) {
    const std::string targets_path = (fs::path(options.out) / "targets.txt").string();
    writeTargets(targets_path, masking->targets().history(), header);
    report["outputs"]["targets"] = targets_path;
    report["targets"] = {{"count", masking->targets().targetCount()},
                         {"samples", masking->targets().history().size()},
                         {"retracked_frames", masking->retrackedFrames()},
                         {"single_pass", masking->singlePass()},
                         {"mean_masked_fraction", summary.frames ? double(masking->maskedPixels()) /
                                                                       (double(summary.frames) * sensor.camera.width *
                                                                        sensor.camera.height)
                                                                 : 0.0}};
  }
  if (error.empty() && dataset.groundTruth() && summary.trajectory.size() >= 3)
    evaluateRun(*dataset.groundTruth(), summary, options, report);
  report["status"] = !error.empty() ? "failed" : interruptRequested() ? "interrupted" : "completed";
  if (interruptRequested()) report["interrupted_by"] = interruptSignalName();  // issue 15
  if (!error.empty()) report["error"] = error;
  writeFileAtomic((fs::path(options.out) / "run.json").string(), report.dump(2) + "\n");
  if (!error.empty()) {
    if (summary.frames == 0) fail("{} (no pose was estimated, so no trajectory was written; {} says so)", error,
                                  (fs::path(options.out) / "run.json").string());
    fail("{} (the {} poses before it are in {})", error, summary.frames, trajectory_path);
  }
  return summary;
}

}  // namespace rgbdslam
