// The Python module `rgbdslam` (pybind11, numpy): the camera, TUM-layout datasets, the Slam facade frame by
// frame, and the TUM benchmark evaluation. See README.md ("Python") and python/tests/test_rgbdslam.py.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/evaluate.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam.h"

namespace py = pybind11;
using namespace rgbdslam;

namespace {

/// A numpy array of dtype T, ndim dims (and the given trailing sizes where >= 0), C-contiguous; else ValueError
/// naming the argument.
py::array checkedArray(const py::handle& obj, const char* name, const py::dtype& dtype, const char* dtype_name,
                       std::vector<py::ssize_t> shape) {
  if (!py::isinstance<py::array>(obj))
    throw py::value_error(std::string(name) + ": expected a numpy array, got " + std::string(py::str(obj.get_type())));
  auto a = py::reinterpret_borrow<py::array>(obj);
  if (!a.dtype().is(dtype))
    throw py::value_error(std::string(name) + ": expected dtype " + dtype_name + ", got " + std::string(py::str(a.dtype())));
  if (a.ndim() != static_cast<py::ssize_t>(shape.size()))
    throw py::value_error(std::string(name) + ": expected " + std::to_string(shape.size()) + " dimensions, got " +
                          std::to_string(a.ndim()));
  for (std::size_t k = 0; k < shape.size(); ++k)
    if (shape[k] >= 0 && a.shape(k) != shape[k]) {
      std::string want = "(", got = "(";
      for (std::size_t j = 0; j < shape.size(); ++j) {
        want += (j ? ", " : "") + (shape[j] >= 0 ? std::to_string(shape[j]) : std::string("*"));
        got += (j ? ", " : "") + std::to_string(a.shape(j));
      }
      throw py::value_error(std::string(name) + ": expected shape " + want + "), got " + got + ")");
    }
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + ": the array must be C-contiguous (use numpy.ascontiguousarray)");
  return a;
}

py::array_t<double> matrix44(const Eigen::Isometry3d& T) {
  py::array_t<double> out({4, 4});
  auto m = out.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = T.matrix()(r, c);
  return out;
}

/// (timestamps (N,), poses (N, 4, 4)).
py::tuple trajectoryArrays(const Trajectory& t) {
  py::array_t<double> stamps(static_cast<py::ssize_t>(t.size()));
  py::array_t<double> poses({static_cast<py::ssize_t>(t.size()), py::ssize_t(4), py::ssize_t(4)});
  auto s = stamps.mutable_unchecked<1>();
  auto p = poses.mutable_unchecked<3>();
  for (std::size_t i = 0; i < t.size(); ++i) {
    s(i) = t[i].timestamp;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) p(i, r, c) = t[i].T_world_cam.matrix()(r, c);
  }
  return py::make_tuple(stamps, poses);
}

py::object toPython(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

std::string readText(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail("configuration file {} not found or unreadable", path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

/// A frame as it is stored: raw 16-bit depth (H, W), colour (H, W, 3) RGB.
struct PyFrame {
  int index = 0;
  double timestamp = 0, depth_timestamp = 0;
  std::string rgb_path, depth_path;
  py::array depth, colour;
};

class PyDataset {
 public:
  explicit PyDataset(const std::string& folder, const std::string& camera) {
    DatasetOptions o;
    o.camera = camera;
    dataset_ = std::make_shared<TumDataset>(folder, o);
  }
  std::size_t size() const { return dataset_->size(); }
  PyFrame frame(std::size_t i) const {
    if (i >= dataset_->size()) throw py::index_error("frame " + std::to_string(i) + " out of range");
    const FramePair& e = dataset_->entry(i);
    PyFrame f;
    f.index = static_cast<int>(i);
    f.timestamp = e.rgb_timestamp;
    f.depth_timestamp = e.depth_timestamp;
    f.rgb_path = e.rgb_path;
    f.depth_path = e.depth_path;
    // Raw depth exactly as stored (what Slam.process expects); validated like the C++ reader.
    const cv::Mat raw = cv::imread(e.depth_path, cv::IMREAD_UNCHANGED);
    if (raw.empty()) fail("depth image '{}' is missing or cannot be decoded", e.depth_path);
    if (raw.type() != CV_16UC1) fail("depth image '{}' is not 16-bit single-channel", e.depth_path);
    py::array_t<std::uint16_t> depth({raw.rows, raw.cols});
    for (int v = 0; v < raw.rows; ++v)
      std::memcpy(depth.mutable_data(v, 0), raw.ptr<std::uint16_t>(v), sizeof(std::uint16_t) * raw.cols);
    f.depth = depth;
    const ColourImage colour = readColour(e.rgb_path);
    py::array_t<std::uint8_t> rgb({colour.height(), colour.width(), 3});
    std::memcpy(rgb.mutable_data(), colour.data(), colour.size() * 3);
    f.colour = rgb;
    return f;
  }
  const SensorConfig& sensor() const { return dataset_->sensor(); }
  py::object groundTruth() const {
    if (!dataset_->groundTruth()) return py::none();
    return trajectoryArrays(*dataset_->groundTruth());
  }
  const std::string& folder() const { return dataset_->folder(); }

 private:
  std::shared_ptr<TumDataset> dataset_;
};

struct PyDatasetIterator {
  std::shared_ptr<PyDataset> dataset;
  std::size_t next = 0;
};

class PySlam {
 public:
  PySlam(const SensorConfig& sensor, const py::object& config, bool backend, bool sync) : sensor_(sensor) {
    RunOptions run;
    if (!config.is_none()) {
      const std::string c = py::str(config);
      // A path to a YAML file (as `rgbdslam run --config`), else the YAML text itself.
      std::ifstream probe(c);
      if (probe.good()) applyYamlConfig(readText(c), c, run);
      else applyYamlConfig(c, "config", run);
    }
    if (!backend) run.backend.enabled = false;
    if (sync) run.backend.sync = true;
    slam_ = std::make_unique<Slam>(sensor, slamOptions(run));
  }

  py::array_t<double> process(const py::object& depth_obj, const py::object& colour_obj, double timestamp) {
    const int w = sensor_.camera.width, h = sensor_.camera.height;
    const py::array depth = checkedArray(depth_obj, "depth", py::dtype::of<std::uint16_t>(), "uint16", {h, w});
    RgbdFrame frame;
    frame.index = static_cast<int>(slam_->odometry().size());
    frame.timestamp = timestamp;
    frame.depth = DepthImage(w, h);
    const auto* raw = static_cast<const std::uint16_t*>(depth.data());
    // As readDepth (src/io/image_io.cpp): raw units -> metres, invalid raw values -> 0.
    const float to_metres = static_cast<float>(1.0 / sensor_.depth.scale);
    for (std::size_t i = 0; i < frame.depth.size(); ++i)
      frame.depth[i] = sensor_.depth.isInvalid(raw[i]) ? 0.0f : raw[i] * to_metres;
    if (!colour_obj.is_none()) {
      const py::array colour = checkedArray(colour_obj, "colour", py::dtype::of<std::uint8_t>(), "uint8", {h, w, 3});
      frame.colour = ColourImage(w, h);
      std::memcpy(frame.colour.data(), colour.data(), frame.colour.size() * 3);
    }
    FrameResult r;
    {
      py::gil_scoped_release release;
      r = slam_->process(std::move(frame));
    }
    last_ = r;
    return matrix44(r.T_world_cam);
  }

  py::dict lastResult() const {
    py::dict d;
    d["index"] = last_.index;
    d["timestamp"] = last_.timestamp;
    d["tracked"] = last_.tracked;
    d["recovered"] = last_.recovered;
    d["committed"] = last_.committed;
    d["inlier_ratio"] = last_.inlier_ratio;
    d["rmse"] = last_.rmse;
    d["message"] = last_.message;
    d["unconfirmed_translation"] = last_.unconfirmed.translation;  // FrameResult: a recovery nothing confirmed
    d["unconfirmed_rotation"] = last_.unconfirmed.rotation;
    d["frame_ms"] = last_.frame_ms;
    py::dict stages;
    for (const auto& [k, v] : last_.stage_ms) stages[py::str(k)] = v;
    d["stage_ms"] = stages;
    return d;
  }

  void finish() {
    py::gil_scoped_release release;
    slam_->finish();
    finished_ = true;
  }
  py::tuple trajectory() const { return trajectoryArrays(finished_ ? slam_->finish().trajectory : slam_->odometry()); }
  py::tuple odometry() const { return trajectoryArrays(slam_->odometry()); }
  void saveTrajectory(const std::string& path) const {
    writeTumTrajectory(path, finished_ ? slam_->finish().trajectory : slam_->odometry(), "rgbdslam (python)");
  }
  py::tuple mesh() const {
    const TriangleMesh m = slam_->mesh();
    py::array_t<float> v({static_cast<py::ssize_t>(m.vertices.size()), py::ssize_t(3)});
    py::array_t<std::int32_t> t({static_cast<py::ssize_t>(m.triangles.size()), py::ssize_t(3)});
    py::array_t<std::uint8_t> c({static_cast<py::ssize_t>(m.colours.size() == m.vertices.size() ? m.vertices.size() : 0),
                                 py::ssize_t(3)});
    for (std::size_t i = 0; i < m.vertices.size(); ++i)
      for (int k = 0; k < 3; ++k) v.mutable_at(i, k) = m.vertices[i][k];
    for (std::size_t i = 0; i < m.triangles.size(); ++i)
      for (int k = 0; k < 3; ++k) t.mutable_at(i, k) = m.triangles[i][k];
    if (m.colours.size() == m.vertices.size())
      for (std::size_t i = 0; i < m.colours.size(); ++i)
        c.mutable_at(i, 0) = m.colours[i].r, c.mutable_at(i, 1) = m.colours[i].g, c.mutable_at(i, 2) = m.colours[i].b;
    return py::make_tuple(v, t, c);
  }
  std::string trackerName() const { return slam_->trackerName(); }
  std::size_t frames() const { return slam_->odometry().size(); }

 private:
  SensorConfig sensor_;
  std::unique_ptr<Slam> slam_;
  FrameResult last_;
  bool finished_ = false;
};

}  // namespace

PYBIND11_MODULE(rgbdslam, m) {
  m.doc() = "rgbdslam: RGB-D camera tracking and dense reconstruction (see README.md, section Python)";
  static py::exception<Error> error(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      error(e.what());
    }
  });

  py::class_<SensorConfig>(m, "Camera", "A depth camera: pinhole intrinsics, distortion, depth encoding")
      .def_static("from_yaml", [](const std::string& path) { return readCameraYaml(path); }, py::arg("path"),
                  "Reads a camera.yaml (width height fx fy cx cy [distortion depth_scale depth_invalid colour_registered])")
      .def_static("preset", [](const std::string& name) { return sensorPreset(name); }, py::arg("name"),
                  "tum_fr1, tum_fr2, tum_fr3, 7scenes, icl_nuim")
      .def_property_readonly("name", [](const SensorConfig& s) { return s.name; })
      .def_property_readonly("width", [](const SensorConfig& s) { return s.camera.width; })
      .def_property_readonly("height", [](const SensorConfig& s) { return s.camera.height; })
      .def_property_readonly("fx", [](const SensorConfig& s) { return s.camera.fx; })
      .def_property_readonly("fy", [](const SensorConfig& s) { return s.camera.fy; })
      .def_property_readonly("cx", [](const SensorConfig& s) { return s.camera.cx; })
      .def_property_readonly("cy", [](const SensorConfig& s) { return s.camera.cy; })
      .def_property_readonly("depth_scale", [](const SensorConfig& s) { return s.depth.scale; })
      .def_property_readonly("depth_invalid", [](const SensorConfig& s) { return s.depth.invalid; })
      .def_property_readonly("colour_registered", [](const SensorConfig& s) { return s.colour_registered; })
      .def_property_readonly("distortion", [](const SensorConfig& s) {
        const Distortion& d = s.camera.distortion;
        return std::vector<double>{d.k1, d.k2, d.p1, d.p2, d.k3};
      })
      .def("__repr__", [](const SensorConfig& s) {
        return fmt::format("Camera({}, {}x{}, fx={:g}, fy={:g}, cx={:g}, cy={:g}, depth_scale={:g})", s.name, s.camera.width,
                           s.camera.height, s.camera.fx, s.camera.fy, s.camera.cx, s.camera.cy, s.depth.scale);
      });

  py::class_<PyFrame>(m, "Frame", "One associated frame: raw uint16 depth (H, W) and RGB uint8 colour (H, W, 3)")
      .def_readonly("index", &PyFrame::index)
      .def_readonly("timestamp", &PyFrame::timestamp, "colour timestamp (the trajectory is reported at these)")
      .def_readonly("depth_timestamp", &PyFrame::depth_timestamp)
      .def_readonly("rgb_path", &PyFrame::rgb_path)
      .def_readonly("depth_path", &PyFrame::depth_path)
      .def_readonly("depth", &PyFrame::depth)
      .def_readonly("colour", &PyFrame::colour);

  py::class_<PyDatasetIterator>(m, "_DatasetIterator")
      .def("__iter__", [](PyDatasetIterator& it) -> PyDatasetIterator& { return it; })
      .def("__next__", [](PyDatasetIterator& it) {
        if (it.next >= it.dataset->size()) throw py::stop_iteration();
        return it.dataset->frame(it.next++);
      });

  py::class_<PyDataset, std::shared_ptr<PyDataset>>(m, "Dataset", "A TUM-layout sequence folder")
      .def(py::init<const std::string&, const std::string&>(), py::arg("path"), py::arg("camera") = "")
      .def("__len__", &PyDataset::size)
      .def("__getitem__", &PyDataset::frame)
      .def("__iter__", [](std::shared_ptr<PyDataset> d) { return PyDatasetIterator{std::move(d), 0}; })
      .def_property_readonly("camera", &PyDataset::sensor)
      .def_property_readonly("folder", &PyDataset::folder)
      .def_property_readonly("groundtruth", &PyDataset::groundTruth,
                             "(timestamps (N,), poses (N, 4, 4)) camera-to-world, or None");

  m.def("read_dataset", [](const std::string& path, const std::string& camera) {
          return std::make_shared<PyDataset>(path, camera);
        },
        py::arg("path"), py::arg("camera") = "",
        "Opens a TUM-layout folder (camera from camera.yaml, the TUM list header, or `camera` = preset / yaml path); "
        "iterating yields Frame objects");

  py::class_<PySlam>(m, "Slam", "The whole system (pipeline/slam.h): frames in, poses and a mesh out")
      .def(py::init<const SensorConfig&, const py::object&, bool, bool>(), py::arg("camera"),
           py::arg("config") = py::none(), py::arg("backend") = true, py::arg("sync") = false,
           "config: a YAML file path or YAML text as `rgbdslam run --config` takes; backend=False: odometry only; "
           "sync=True: the back-end on the calling thread (deterministic)")
      .def("process", &PySlam::process, py::arg("depth"), py::arg("colour"), py::arg("timestamp"),
           "depth: uint16 (H, W) raw as stored (the camera's depth_scale converts it); colour: uint8 (H, W, 3) RGB "
           "or None. Returns the camera-to-world pose (4x4) of the front-end")
      .def_property_readonly("last_result", &PySlam::lastResult, "what process() reported for the last frame")
      .def("finish", &PySlam::finish, "joins and optimises the back-end; the frame loop is over")
      .def("trajectory", &PySlam::trajectory,
           "(timestamps, poses (N, 4, 4)): optimised after finish(), the front-end's before")
      .def("odometry", &PySlam::odometry, "(timestamps, poses (N, 4, 4)) of the front-end")
      .def("save_trajectory", &PySlam::saveTrajectory, py::arg("path"), "TUM format, like OUT/trajectory.txt")
      .def("mesh", &PySlam::mesh, "(vertices float32 (N, 3), triangles int32 (M, 3), colours uint8 (N, 3))")
      .def_property_readonly("tracker", &PySlam::trackerName)
      .def_property_readonly("frames", &PySlam::frames);

  m.def("evaluate", [](const std::string& gt_path, const std::string& est_path, double delta, const std::string& unit) {
          if (!(std::isfinite(delta) && delta > 0)) throw py::value_error("delta: must be a positive number");
          if (unit != "s" && unit != "f") throw py::value_error("delta_unit: expected 's' or 'f', got '" + unit + "'");
          EvaluateFilesOptions options;  // what `rgbdslam eval` runs (src/eval/evaluate.cpp), without files written
          options.gt_path = gt_path;
          options.est_path = est_path;
          options.rpe.delta = delta;
          options.rpe.unit = unit == "f" ? DeltaUnit::Frames : DeltaUnit::Seconds;
          const EvaluateFilesResult r = evaluateFiles(options);
          return toPython(toJson(r.ate, r.rpe));
        },
        py::arg("gt_path"), py::arg("est_path"), py::arg("delta") = 1.0, py::arg("delta_unit") = "s",
        "ATE and RPE as `rgbdslam eval --json` writes them");
}
