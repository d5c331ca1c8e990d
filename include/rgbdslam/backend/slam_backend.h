#pragma once
// The SLAM back-end of seed 002 (Sect. III): the front-end's tracked frames are cut into sub-maps; a registration
// handler computes the edge between consecutive sub-maps (in-sub-map motion composed with a registration of the
// last frame of sub-map i and the first frame of i+1, Sect. III-2/3); a graph handler adds the nodes, searches and
// verifies loops (Sect. III-4) and optimises the pose graph. The three handlers run on their own threads joined by
// bounded queues ("InfiniTAMHandler, NICPHandler, GraphHandler"), or all on the caller's thread in synchronous
// mode, which is bit-identical run to run.
//
// The fusion of each frame into the open sub-map's model (InfiniTAMHandler's integration) runs on a fourth thread
// fed by a bounded queue of shared frames (no copy) in threaded mode, so the frame's thread only hands the frame
// over (issue 13 / 17: the back-end's cost on the frame's thread); a sub-map is closed once its last frame is
// fused, so the registration handler sees the same sub-maps as in synchronous mode. With track_submap, or with
// fuse_with_tracker (the default for the `tsdf` tracker: the sub-map is the twin of the tracker's world volume, one
// projection for both), the tracker fuses the open sub-map itself on the frame's thread and addFrame(fused=true)
// only records the frame; the fusion thread then idles.
//
// Real-time mode: the front-end (addFrame) never waits on the back-end (only, briefly, on its own fusions), and the sub-map boundaries depend only on
// the data (the motion limits), never on thread timing: a closed sub-map that does not fit the bounded registration
// queue waits in a front-end-side pending list (FIFO) and is pushed, without waiting, on a later frame; finish()
// pushes what is left (waiting then). The handlers see the same sub-maps in the same order as in synchronous mode,
// so the two modes give the same graph, loops and trajectory up to floating-point reduction order (TBB threads).
#include <Eigen/Geometry>
#include <condition_variable>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "rgbdslam/backend/bounded_queue.h"
#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/backend/submap.h"
#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/core/unconfirmed_motion.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "rgbdslam/preprocess/landmarks.h"
#include "rgbdslam/registration/registration.h"

namespace rgbdslam {

class TsdfVolume;  // mapping/tsdf_volume.h

/// Which hand-overs between consecutive sub-maps are registered (backend.sequential_registration).
enum class SequentialRegistration { Always, AfterLoss, Never };
std::string toString(SequentialRegistration mode);
/// "always" | "after-loss" | "never"; throws Error naming the key otherwise.
SequentialRegistration parseSequentialRegistration(const std::string& name);

struct BackendOptions {
  bool enabled = true;   ///< `rgbdslam run` runs the back-end (--no-backend turns it off)
  bool sync = false;     ///< all three handlers on the caller's thread (deterministic)
  // Sub-maps (Sect. III-1, IV).
  double submap_translation = 0.3;    ///< metres moved since the sub-map began that start a new one
  double submap_rotation_deg = 90.0;  ///< degrees turned since the sub-map began that start a new one
  int queue_capacity = 4;             ///< of both queues
  /// Nice value of the three handler threads (Linux; 0 = the frame loop's priority, up to 19): loop search and
  /// registration wait for the cores the frame loop leaves instead of slowing its frames.
  int thread_nice = 10;
  // Registration of frames (Sect. III-2): NICP by default, as in the paper.
  RegistrationOptions registration = defaultRegistration();
  LandmarkOptions landmarks = defaultLandmarks();
  PyramidOptions pyramid = defaultPyramid();  ///< only level 0 is built (normals, curvature)
  double min_inlier_ratio = 0.3;  ///< a sequential registration below this falls back to odometry
  /// Which hand-overs (the last frame of a sub-map, the first of the next) are registered and fused with the
  /// front-end's motion: `always` (Sect. III-2/3: the paper's tracker restarts in every sub-map, so nothing else
  /// links them), `after-loss` (only where the front-end lost track between the two: frames were rejected since the
  /// last accepted one) or `never`. Elsewhere the motion of a front-end that tracks against its model (recovered
  /// frames included: recovery verifies against the model) is the better measurement; the registration of two
  /// frames only adds its error (docs/backend.md).
  SequentialRegistration sequential_registration = SequentialRegistration::AfterLoss;
  /// Uncertainty of the front-end's motion between two consecutive frames: the prior the sequential registration
  /// is fused with (information-weighted), so that directions a registration cannot see (a camera sliding along a
  /// flat wall) keep the odometry instead of the registration's arbitrary slide.
  /// Floor added to a sequential registration's covariance before it is fused with the odometry: J^T W J / sigma^2
  /// over thousands of landmarks claims sub-millimetre precision, while on synthetic Kinect noise consecutive frames
  /// register centimetres off (sliding along flat walls).
  double registration_sigma_floor_translation = 0.03;  ///< m
  double registration_sigma_floor_rotation_deg = 1.5;  ///< deg
  double frame_sigma_translation = 0.005;  ///< m
  double frame_sigma_rotation_deg = 0.25;  ///< deg
  /// Drift of the in-sub-map odometry, added to the registration covariance of a sequential edge: variance
  /// sigma_t^2 per metre travelled and sigma_r^2 per radian turned inside the sub-map (a random walk), plus
  /// a floor. The paper sets this covariance to zero (InfiniTAM's model-based tracking); a frame-to-frame front-end
  /// drifts, and without it loops could not pull the graph.
  double odometry_sigma_translation = 0.03;  ///< m per sqrt(m)
  double odometry_sigma_rotation_deg = 3.0;  ///< deg per sqrt(rad)
  double odometry_sigma_floor_translation = 0.002;  ///< m
  double odometry_sigma_floor_rotation_deg = 0.1;    ///< deg
  /// A frame recovered after an unhealthy estimate that no second start confirmed (UnconfirmedMotion) breaks the
  /// odometry's continuity: its edge gets sigma = this x its distance from the motion prior, a weak prior, so that a
  /// loop that disagrees corrects that edge instead of bending the whole chain (0 = the drift model only).
  double unconfirmed_sigma_scale = 10.0;
  // Loops (Sect. III-4).
  double loop_distance = 0.3;      ///< candidate when the node positions are closer than this (m) ...
  double loop_angle_deg = 90.0;    ///< ... and the orientations differ by less than this
  int loop_exclude_recent = 3;     ///< the N most recent nodes are not loop candidates
  int loop_max_candidates = 3;     ///< nearest candidates verified per new node
  double loop_min_inlier_ratio = 0.3;       ///< verification: registration inlier ratio at least this ...
  double loop_max_sigma_translation = 0.01;  ///< ... and the largest translational std. dev. below this (m) ...
  double loop_max_sigma_rotation_deg = 1.0;  ///< ... and the largest rotational std. dev. below this (deg) ...
  double loop_max_rmse = 0.04;               ///< ... and the RMS point distance below this (m)
  /// Loop registrations (two views up to loop_distance / loop_angle_deg apart, partial overlap, from a drifted seed)
  /// run on the views' mutual overlap at the seed, this many pixels inside the border (< 0: whole views), and with
  /// the photogeometric search of seed 000 Eq. 4 at this alpha: on the synthetic loop, geometry alone slid 4-11 cm
  /// along walls (3 of 5 accepted loops 13-111 mm off the truth), overlap + colour keep them within 1.5-8.5 mm.
  double loop_overlap_margin = 20;
  float loop_alpha = 0.6f;
  int loop_seed_turns = 2;  ///< extra seeds per side: the estimate turned by k * loop_seed_turn_deg about camera y
  double loop_seed_turn_deg = 5.0;
  /// The turned starts are skipped when the registration from the estimate already pairs this share of the
  /// landmarks (a turned start can then gain less than the rest, not a basin); above 1: always tried.
  double loop_seed_skip_inlier_ratio = 0.99;
  double loop_max_correction = 0.2;          ///< ... and the registration moved the pose less than this (m) from
                                             ///< the graph's estimate (a slide along a flat wall moves it far)
  double loop_sigma_floor_translation = 0.01;  ///< added to a loop's covariance (registration is overconfident)
  double loop_sigma_floor_rotation_deg = 0.5;
  /// Loop verification after the registration (issue 17): the two sub-maps' first views, at 1/view_factor
  /// resolution, must agree once aligned, in both directions: of the pixels of one view that land on measured depth
  /// in the other, at least loop_min_consistent are within loop_consistency_tolerance (+ loop_consistency_
  /// tolerance_quadratic * z^2, Kinect noise) of it, at most loop_max_free_space lie in front of it (in space the
  /// other view saw through), and the grey values of the consistent pairs correlate (NCC >= loop_min_ncc).
  bool loop_check_views = true;
  int view_factor = 4;
  double loop_consistency_tolerance = 0.02;            ///< m
  double loop_consistency_tolerance_quadratic = 0.01;  ///< m per m^2
  double loop_min_overlap = 0.6;       ///< fraction of valid pixels landing on the other view's valid depth
  double loop_min_consistent = 0.6;
  double loop_max_free_space = 0.1;
  double loop_min_ncc = 0.85;          ///< < -1 disables the photometric test (no colour)
  /// Multiplies a loop registration's covariance (ICP's J^T W J / sigma^2 treats thousands of correlated landmark
  /// residuals as independent, so it is over-confident) before its floor is added.
  double loop_covariance_scale = 1.0;
  /// A verified loop is used only when it disagrees with the graph's current estimate by more than its own noise:
  /// chi2 under its information >= this (the 95 % quantile of chi2(6)); otherwise it confirms the estimate and is
  /// kept inactive (0 = use every verified loop).
  double loop_min_innovation_chi2 = 12.592;
  PoseGraphOptimizerOptions optimizer;  ///< robust loss on loop edges, outlier rejection
  ConsistencyGateOptions gate;          ///< "never worse": an inconsistent optimisation is not applied
  bool optimise_on_loop = true;         ///< optimise whenever a loop is accepted (always once at the end)
  // The map.
  PointCloudModelOptions cloud;  ///< the point-cloud sub-map model and the global cloud's voxel
  SubmapModelKind submap_model = SubmapModelKind::Tsdf;  ///< the model `rgbdslam run` gives its factory
  /// TSDF sub-maps: mesh.ply / cloud.ply from one volume into which every sub-map is resampled at its optimised
  /// pose (overlaps fused into one surface); false: the sub-maps' meshes overlaid.
  bool fuse_submaps = true;
  /// Issue 12.2, one fusion per frame: the `tsdf` tracker ray-casts the open TSDF sub-map and fuses each frame there
  /// only, instead of into a world volume of its own as well (seed 002 Sect. III-1). Off by default: measured less
  /// accurate than the world volume (fr1_rpy_100 ATE 0.0171 vs 0.0169 m, 7scenes_500 0.0349 vs 0.0310 m with the
  /// resampled hand-over; 0.0197 / 0.0581 m with 10 seed frames only) and not faster (the hand-over's resample,
  /// ~290 ms per sub-map, costs what the second fusion did); docs/backend.md.
  bool track_submap = false;
  /// Issue 17, the back-end's cost: the `tsdf` tracker (with its own world volume) fuses each accepted frame into
  /// the open TSDF sub-map in the same pass as into its world volume (TsdfVolume::integrate's twin: one projection,
  /// the sub-map laid on the world grid), instead of the back-end's fusion thread integrating it a second time.
  /// false, or another tracker: the fusion thread. The trajectory is the same either way (registrations use the
  /// frames, not the volumes).
  bool fuse_with_tracker = true;
  /// The hand-over at a sub-map start when the tracker tracks the open sub-map: the last this many committed
  /// frames are fused into the new sub-map ...
  int submap_seed_frames = 0;
  /// ... and the previous sub-map's surface is resampled into it (fuseVolumeInto), so the tracker keeps the map
  /// it had. Each sub-map then holds the surface of those before it as well.
  bool submap_seed_previous = true;

  static RegistrationOptions defaultRegistration();
  static LandmarkOptions defaultLandmarks();
  static PyramidOptions defaultPyramid();
};

/// Throws Error naming the option for invalid values.
void validate(const BackendOptions& options);

/// mean / min / max / variance of a timing series, in milliseconds (seed 002 Table II).
struct TimingStats {
  std::vector<double> samples_ms;
  void add(double ms) { samples_ms.push_back(ms); }
  nlohmann::json toJson() const;
};

/// A sub-map's first view at reduced resolution (depth in metres, 0 = none; grey 0-255, empty without colour),
/// kept for the loop consistency test.
struct CompactView {
  PinholeCamera camera;
  DepthImage depth;
  GreyImage grey;
};
/// Every factor-th pixel's depth (nearest, no averaging across edges) and the mean grey of its factor x factor block.
CompactView makeCompactView(const RgbdFrame& frame, const PinholeCamera& camera, int factor);

struct ViewConsistency {
  double overlap = 0;     ///< of the valid source pixels, the fraction landing on valid target depth (min of both ways)
  double consistent = 0;  ///< of those, the fraction within the tolerance (min of both ways)
  double free_space = 0;  ///< of those, the fraction in front of the other view's surface (max of both ways)
  double ncc = -2;        ///< normalised cross-correlation of the consistent pairs' grey values (-2: no colour)
  std::size_t pairs = 0;  ///< consistent pairs, both ways
};
/// Geometric and photometric agreement of two views related by T_target_source (issue 17's loop verification).
ViewConsistency viewConsistency(const CompactView& source, const CompactView& target,
                                const Eigen::Isometry3d& T_target_source, double tolerance, double tolerance_quadratic);

struct LoopRecord {
  int from = 0, to = 0;  ///< candidate node (older) and new node
  ViewConsistency views;  ///< the verification's view test (when it ran)
  bool views_checked = false;
  bool confirming = false;    ///< verified, but within its noise of the graph's estimate: kept inactive
  double innovation_chi2 = 0;  ///< chi2 of the verified loop at the graph's estimate before it was added
  bool accepted = false;
  bool deactivated = false;  ///< accepted by verification, later rejected by the optimisation as an outlier
  std::string reason;        ///< why it was rejected
  double inlier_ratio = 0, rmse = 0, sigma_translation = 0, sigma_rotation_deg = 0;
  int starts = 0;  ///< registrations tried: the estimate, and the turned starts unless the first was tight
  Eigen::Isometry3d T_from_to = Eigen::Isometry3d::Identity();
};

struct BackendResult {
  Trajectory trajectory;  ///< every frame: optimised sub-map pose composed with its in-sub-map pose
  PoseGraph graph;        ///< after the final optimisation
  std::vector<LoopRecord> loops;
  PointCloud cloud;       ///< all sub-maps at their optimised poses, voxel-downsampled
  /// The sub-maps' meshes overlaid at their optimised poses when they were not fused (fuse_submaps off; empty for
  /// the point-cloud model). Empty when fused_volume holds the map: its mesh is streamed to mesh.ply from there,
  /// so the result never holds the whole mesh (issue 13, bounded memory); mapMesh() gives it either way.
  TriangleMesh mesh;
  /// The TSDF sub-maps fused into one volume at their optimised poses (fuse_submaps): the map (mesh.ply, views);
  /// null otherwise.
  std::shared_ptr<const TsdfVolume> fused_volume;
  /// The map as one mesh in the world frame: fused_volume's surface (extracted now), else `mesh`.
  TriangleMesh mapMesh() const;
  std::size_t submaps = 0;
  std::vector<std::size_t> submap_first_frame;  ///< index into `trajectory` of each sub-map's first frame
  nlohmann::json report;  ///< timings (Table II), queues, latency, loops, optimisation
};

/// A frame registration cloud: landmarks with normals and curvature (NICP).
RegistrationCloud makeBackendCloud(const RgbdFrame& frame, const PinholeCamera& camera, const BackendOptions& options);

/// The landmarks of `cloud` that project inside the image of a camera at T_other_cloud^-1 (at least `margin` pixels
/// from its border, in front of it): the part of a view that another view can see.
RegistrationCloud overlapCloud(const RegistrationCloud& cloud, const Eigen::Isometry3d& T_other_cloud,
                               const PinholeCamera& camera, double margin);
/// registerClouds on the mutual overlap of the two views at the initial pose: with partial overlap, the landmarks
/// that the other view cannot see find their nearest neighbours on its image border and pull the result sideways.
RegistrationResult registerOverlap(const RegistrationCloud& source, const RegistrationCloud& target,
                                   const Eigen::Isometry3d& T_target_source, const PinholeCamera& camera,
                                   const RegistrationOptions& options, double margin);

class SlamBackend {
 public:
  /// camera: the ideal pinhole of the frames. model_factory: the sub-map model (default: the point cloud of
  /// options.cloud). Starts the handler threads unless options.sync. Throws Error for invalid options.
  SlamBackend(const BackendOptions& options, const PinholeCamera& camera, SubmapModelFactory model_factory = {});
  ~SlamBackend();
  SlamBackend(const SlamBackend&) = delete;
  SlamBackend& operator=(const SlamBackend&) = delete;

  /// The front-end's side, one call per frame in order, after tracking: fuses the frame into the current
  /// sub-map and closes it when its motion limits are reached. Never waits on the back-end unless options.sync.
  /// tracking_ms: the tracker's time for the frame (reported with the fusion time as the front-end's time).
  /// Throws Error for a non-finite pose or for an error raised earlier by a back-end thread.
  /// fused: the caller already fused the frame into the open sub-map (openSubmapFor), so it is only recorded.
  /// unconfirmed: widens the sequential edge whose span holds the frame (Submap::unconfirmed_variance_*).
  void addFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms = 0.0,
                bool fused = false, UnconfirmedMotion unconfirmed = {});
  /// The same for a shared frame: it is kept (as the sub-map's candidate last frame) without a copy.
  void addFrame(std::shared_ptr<const RgbdFrame> frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms = 0.0,
                bool fused = false, UnconfirmedMotion unconfirmed = {});
  /// The open sub-map that an accepted frame at T_world_cam goes into: the current one, or a new one started on
  /// this frame when the motion limits are reached (the same decision addFrame takes, so addFrame on the same
  /// frame and pose then keeps it). For a tracker that tracks against the open sub-map and fuses into it itself
  /// (seed 002 Sect. III-1: each sub-map is the tracker's scene; issue 12.2, one fusion per frame); it may touch
  /// the model only until the next call. `started`: this frame begins the sub-map.
  struct OpenSubmap {
    SubmapModel* model = nullptr;
    Eigen::Isometry3d T_world_submap = Eigen::Isometry3d::Identity();
    bool started = false;
  };
  OpenSubmap openSubmapFor(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam);
  /// A frame the front-end rejected (tracking lost, not recovered): its pose (the motion model's) joins the current
  /// sub-map's trajectory so that every frame gets an optimised pose, but nothing is fused, no sub-map starts or
  /// ends on it, and it is never a sub-map's first or last frame.
  void addRejectedFrame(int index, double timestamp, const Eigen::Isometry3d& T_world_cam, double tracking_ms = 0.0);
  /// Closes the last sub-map, waits for the handlers, runs the final optimisation and builds the outputs.
  /// Call once; rethrows an error of a back-end thread.
  BackendResult finish();

  /// Injects a loop edge into the graph handler's input (tests: a deliberately false loop). Applied before the
  /// loop search of the next node handled; the edge goes through the same robust optimisation as real loops.
  void injectLoop(const PoseGraphEdge& edge);

 private:
  struct RegisteredSubmap {
    std::shared_ptr<Submap> submap;
    std::shared_ptr<const RegistrationCloud> first_cloud;
    std::shared_ptr<const CompactView> first_view;
    std::optional<PoseGraphEdge> edge;  ///< to the previous sub-map (none for the first)
    bool registration_valid = true;
  };

  void closeCurrentSubmap();
  /// Moves pending sub-maps into the registration queue while it has room (never waits unless `wait`).
  void flushPending(bool wait);
  void startSubmap(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam);
  RegisteredSubmap registrationStep(std::shared_ptr<Submap> submap);
  void graphStep(RegisteredSubmap item);
  void registrationLoop();
  void graphLoop();
  void rethrowIfFailed();
  Matrix6d driftCovariance(const Submap& submap) const;
  Matrix6d registrationInformation(const Matrix6d& information) const;
  Matrix6d floorCovariance(double sigma_t, double sigma_r_deg) const;

  BackendOptions options_;
  PinholeCamera camera_;
  SubmapModelFactory model_factory_;
  Timer clock_;

  // Front-end state (caller's thread).
  std::shared_ptr<Submap> current_;
  std::shared_ptr<const RgbdFrame> last_frame_;  ///< the open sub-map's last accepted frame, shared
  Eigen::Isometry3d last_T_submap_cam_ = Eigen::Isometry3d::Identity();
  int next_submap_id_ = 0;
  std::deque<std::shared_ptr<Submap>> pending_;  ///< closed, not yet in the (full) registration queue
  std::size_t deferred_pushes_ = 0;   ///< closed sub-maps that had to wait in pending_
  std::size_t max_pending_ = 0;
  TimingStats tracking_ms_, fusion_ms_, frontend_ms_, seed_ms_;
  bool finished_ = false;
  bool rejected_since_accepted_ = false;  ///< frames were rejected since the last accepted one
  UnconfirmedMotion unconfirmed_variance_;  ///< summed squares (m^2, rad^2) since the current sub-map's first frame

  // Registration handler state.
  std::shared_ptr<Submap> previous_;
  // The previous sub-map's last frame, whose cloud is made only for a hand-over that is registered (or the cloud
  // itself, when that frame was also the sub-map's first).
  RgbdFrame previous_last_frame_;
  std::shared_ptr<const RegistrationCloud> previous_last_cloud_;
  TimingStats registration_ms_;
  std::size_t sequential_registrations_ = 0, registration_failures_ = 0;

  // Graph handler state.
  PoseGraph graph_;
  std::vector<std::shared_ptr<Submap>> submaps_;
  std::vector<std::shared_ptr<const RegistrationCloud>> first_clouds_;
  std::vector<std::shared_ptr<const CompactView>> first_views_;
  std::vector<ConsistentOptimisationReport> gate_reports_;
  void optimise(const char* when);
  std::vector<LoopRecord> loops_;
  std::vector<std::size_t> loop_record_of_edge_;  ///< edge index -> loops_ index (npos for sequential/injected)
  std::vector<std::size_t> unapplied_loops_;  ///< active loop edges added since the last applied optimisation
  TimingStats loop_search_ms_, optimisation_ms_, latency_ms_;
  std::vector<PoseGraphReport> optimisations_;
  std::mutex inject_mutex_;
  std::vector<PoseGraphEdge> injected_;

  // Fusion handler (threaded mode): frames of the open sub-map, fused in order on fusion_thread_.
  struct FusionJob {
    std::shared_ptr<Submap> submap;
    std::shared_ptr<const RgbdFrame> frame;
    Eigen::Isometry3d T_submap_cam = Eigen::Isometry3d::Identity();
  };
  void fusionLoop();
  /// Waits until every frame handed to the fusion handler is fused (or the handler failed).
  void waitForFusions();
  BoundedQueue<FusionJob> fusion_queue_;
  std::mutex fusion_mutex_;
  std::condition_variable fusion_progress_;
  std::size_t fusions_queued_ = 0, fusions_done_ = 0;  ///< guarded by fusion_mutex_
  bool fusion_failed_ = false;                         ///< guarded by fusion_mutex_
  std::thread fusion_thread_;

  BoundedQueue<std::shared_ptr<Submap>> submap_queue_;
  BoundedQueue<RegisteredSubmap> registered_queue_;
  std::thread registration_thread_, graph_thread_;
  std::mutex error_mutex_;
  std::exception_ptr error_;
};

}  // namespace rgbdslam
