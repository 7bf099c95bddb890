// The Python module `tongs` (issue 9): the C++ Planner on numpy arrays, cloud IO, the demo scene
// and the PNG drawing of `tongs detect`. A thin adapter at the edge (STYLE.md §1): no algorithm
// lives here, every number comes from the C++ engine.
//
// Input copies, stated honestly:
//  - points as a tuple (x, y, z) of three C-contiguous float32 (N,) arrays: the Observation's
//    CloudView points straight into the numpy buffers (zero copy in the adapter; verified by
//    tests/python/test_module.py through _observation_pointers, which runs the same conversion).
//  - points as a C-contiguous float32 (N, 3) array: one de-interleaving copy into adapter-owned
//    SoA columns (CloudView has no stride), reused across calls of one Planner.
//  - T_base_camera given: points are in the camera frame and are transformed into that same
//    adapter buffer (the transform is the copy).
//  In every case Planner::plan() then copies x/y/z once into its Workspace (engine/planner.cc
//  LoadInput), because preprocessing works in place on the planner's own buffer.
// Nothing is converted implicitly: float64, wrong shapes and strided arrays raise instead of
// being copied behind the caller's back.
//
// Errors: tongs::Error keeps its message; kInvalidInput -> ValueError, kIo -> OSError, other
// codes -> RuntimeError. Wrong Python types / dtypes -> TypeError, wrong shapes or layout ->
// ValueError. The GIL is released while plan(), draw() and the readers run.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "draw.h"
#include "engine/planner.h"
#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "sim/render.h"

namespace py = pybind11;

namespace tongs::python {
namespace {

using FloatArray = py::array_t<float, py::array::c_style>;

// ---------------------------------------------------------------------------------------------
// Argument checks: numpy arrays are taken as they are (no forcecast), with messages that say
// what was expected and what came.

std::string DtypeName(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

std::string ShapeString(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

py::array AsArray(const py::handle& h, const char* name) {
  if (!py::isinstance<py::array>(h))
    throw py::type_error(std::string(name) + " must be a numpy.ndarray, got " +
                         py::str(py::type::of(h)).cast<std::string>());
  return py::reinterpret_borrow<py::array>(h);
}

void CheckDtype(const py::array& a, const char* name, const py::dtype& want, const char* want_name) {
  if (!a.dtype().is(want) && !a.dtype().equal(want))
    throw py::type_error(std::string(name) + " must have dtype " + want_name + ", got " + DtypeName(a) +
                         " (convert explicitly, e.g. np.ascontiguousarray(a, dtype=np." + want_name + "))");
}

void CheckContiguous(const py::array& a, const char* name) {
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + " must be C-contiguous (use np.ascontiguousarray)");
}

/// A C-contiguous float32 array of shape (rows, cols) (cols = 0: 1-D of length rows; rows < 0: any).
FloatArray FloatArg(const py::handle& h, const char* name, py::ssize_t rows, py::ssize_t cols) {
  py::array a = AsArray(h, name);
  CheckDtype(a, name, py::dtype::of<float>(), "float32");
  const bool shape_ok = cols == 0 ? (a.ndim() == 1 && (rows < 0 || a.shape(0) == rows))
                                  : (a.ndim() == 2 && a.shape(1) == cols && (rows < 0 || a.shape(0) == rows));
  if (!shape_ok) {
    const std::string r = rows < 0 ? "N" : std::to_string(rows);
    throw py::value_error(std::string(name) + " must have shape " + (cols == 0 ? "(" + r + ",)" : "(" + r + ", " + std::to_string(cols) + ")") +
                          ", got " + ShapeString(a));
  }
  CheckContiguous(a, name);
  return py::reinterpret_borrow<FloatArray>(a);
}

/// A rigid transform from a (4, 4) array-like of numbers (any float dtype; small, so converted).
Isometry3 TransformArg(const py::handle& h, const char* name) {
  py::array_t<double, py::array::c_style | py::array::forcecast> m;
  try {
    m = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(h);
  } catch (const py::error_already_set&) {
  }
  if (!m || m.ndim() != 2 || m.shape(0) != 4 || m.shape(1) != 4)
    throw py::value_error(std::string(name) + " must be a (4, 4) homogeneous transform");
  Isometry3 T = Isometry3::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      const double v = m.at(r, c);
      if (!std::isfinite(v)) throw py::value_error(std::string(name) + " must be finite, got " + std::to_string(v) +
                                                   " at [" + std::to_string(r) + ", " + std::to_string(c) + "]");
      T.matrix()(r, c) = v;
    }
  return T;
}

Vec3f Vec3Arg(const py::handle& h, const char* name) {
  py::array_t<double, py::array::c_style | py::array::forcecast> v;
  try {
    v = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(h);
  } catch (const py::error_already_set&) {
  }
  if (!v || v.size() != 3) throw py::value_error(std::string(name) + " must be 3 numbers (x, y, z)");
  const double* d = v.data();
  // Non-finite values pass through: the Planner names them in its own error.
  return Vec3f(static_cast<float>(d[0]), static_cast<float>(d[1]), static_cast<float>(d[2]));
}

// ---------------------------------------------------------------------------------------------
// Clouds between numpy and tongs::Cloud.

/// A cloud as Python sees it: numpy arrays owned by Python, plus what the reader reported.
struct PyCloud {
  FloatArray points;          // (N, 3) float32, base frame [m]
  py::object normals;         // (N, 3) float32 or None
  py::array_t<float> viewpoint;  // (3,) sensor origin [m]
  int width = 0, height = 0;  // organisation (height > 1: organised)
  std::size_t points_in_file = 0, dropped_non_finite = 0;
  py::object source_index;    // (N,) uint32 index in the file / pixel, or None
};

FloatArray Interleaved(const float* x, const float* y, const float* z, std::size_t n) {
  FloatArray out({static_cast<py::ssize_t>(n), py::ssize_t{3}});
  float* o = out.mutable_data();
  for (std::size_t i = 0; i < n; ++i) {
    o[3 * i] = x[i];
    o[3 * i + 1] = y[i];
    o[3 * i + 2] = z[i];
  }
  return out;
}

PyCloud ToPy(const Cloud& c, const ReadInfo* info) {
  PyCloud p;
  p.points = Interleaved(c.x.data(), c.y.data(), c.z.data(), c.size());
  p.normals = c.has_normals() ? py::object(Interleaved(c.nx.data(), c.ny.data(), c.nz.data(), c.size())) : py::none();
  const Vec3f vp = c.viewpoints.empty() ? Vec3f::Zero() : c.viewpoints[0];
  p.viewpoint = py::array_t<float>(3, vp.data());
  if (info) {
    p.width = info->width;
    p.height = info->height;
    p.points_in_file = info->points_in_file;
    p.dropped_non_finite = info->dropped_non_finite;
    if (info->source_index.size() == c.size())
      p.source_index = py::array_t<uint32_t>(static_cast<py::ssize_t>(c.size()), info->source_index.data());
  }
  if (!p.source_index) p.source_index = py::none();
  return p;
}

/// Points given to plan()/draw(): an (N, 3) float32 array, a tuple (x, y, z) of (N,) float32
/// arrays, or a tongs.Cloud. The arrays are kept referenced while their memory is in use.
struct PointsArg {
  std::vector<FloatArray> keep;  // the numpy arrays whose memory the views use
  const float *x = nullptr, *y = nullptr, *z = nullptr;
  std::size_t n = 0;
  bool interleaved = false;      // x/y/z point into one (N, 3) array with stride 3
  const float* xyz = nullptr;    // the (N, 3) base pointer when interleaved
  std::optional<Vec3f> viewpoint;  // from a tongs.Cloud
};

PointsArg ParsePoints(const py::handle& h) {
  PointsArg p;
  if (py::isinstance<PyCloud>(h)) {
    const PyCloud& c = h.cast<const PyCloud&>();
    p.keep.push_back(c.points);
    p.xyz = c.points.data();
    p.n = static_cast<std::size_t>(c.points.shape(0));
    p.interleaved = true;
    const float* v = c.viewpoint.data();
    p.viewpoint = Vec3f(v[0], v[1], v[2]);
    return p;
  }
  if (py::isinstance<py::tuple>(h) || py::isinstance<py::list>(h)) {
    py::sequence s = py::reinterpret_borrow<py::sequence>(h);
    if (s.size() != 3) throw py::value_error("points as a sequence must be (x, y, z): 3 arrays, got " + std::to_string(s.size()));
    const char* names[3] = {"points[0] (x)", "points[1] (y)", "points[2] (z)"};
    for (int k = 0; k < 3; ++k) p.keep.push_back(FloatArg(s[static_cast<std::size_t>(k)], names[k], k == 0 ? -1 : p.keep[0].shape(0), 0));
    p.x = p.keep[0].data();
    p.y = p.keep[1].data();
    p.z = p.keep[2].data();
    p.n = static_cast<std::size_t>(p.keep[0].shape(0));
    return p;
  }
  p.keep.push_back(FloatArg(h, "points", -1, 3));
  p.xyz = p.keep[0].data();
  p.n = static_cast<std::size_t>(p.keep[0].shape(0));
  p.interleaved = true;
  return p;
}

/// Interleaved copy of any accepted points argument (for CloudFromArrays).
std::vector<float> InterleavedCopy(const PointsArg& p) {
  std::vector<float> v(3 * p.n);
  if (p.interleaved) {
    if (p.n) std::memcpy(v.data(), p.xyz, v.size() * sizeof(float));
  } else {
    for (std::size_t i = 0; i < p.n; ++i) {
      v[3 * i] = p.x[i];
      v[3 * i + 1] = p.y[i];
      v[3 * i + 2] = p.z[i];
    }
  }
  return v;
}

/// The SoA columns the Observation points at, with the adapter's buffer when a copy is needed.
struct SoaBuffer {
  std::vector<float> x, y, z;
};

/// The one conversion plan() uses: zero copy for (x, y, z) without a transform, otherwise
/// de-interleaved (and transformed) into `buf`.
CloudView ObservationView(const PointsArg& p, const std::optional<Isometry3>& T_base_camera, SoaBuffer& buf) {
  CloudView v;
  v.n = p.n;
  if (!p.interleaved && !T_base_camera) {
    v.x = p.x;
    v.y = p.y;
    v.z = p.z;
    return v;
  }
  buf.x.resize(p.n);
  buf.y.resize(p.n);
  buf.z.resize(p.n);
  const std::size_t s = p.interleaved ? 3 : 1;
  const float* px = p.interleaved ? p.xyz : p.x;
  const float* py_ = p.interleaved ? p.xyz + 1 : p.y;
  const float* pz = p.interleaved ? p.xyz + 2 : p.z;
  if (T_base_camera) {
    const Mat3 R = T_base_camera->linear();
    const Vec3 t = T_base_camera->translation();
    for (std::size_t i = 0; i < p.n; ++i) {
      const Vec3 q = R * Vec3(px[s * i], py_[s * i], pz[s * i]) + t;
      buf.x[i] = static_cast<float>(q.x());
      buf.y[i] = static_cast<float>(q.y());
      buf.z[i] = static_cast<float>(q.z());
    }
  } else {
    for (std::size_t i = 0; i < p.n; ++i) {
      buf.x[i] = px[s * i];
      buf.y[i] = py_[s * i];
      buf.z[i] = pz[s * i];
    }
  }
  v.x = buf.x.data();
  v.y = buf.y.data();
  v.z = buf.z.data();
  return v;
}

// ---------------------------------------------------------------------------------------------
// Planner and Result.

/// A copy of one Result (the C++ reference is only valid until the next plan()).
struct PyResult {
  std::vector<Grasp> grasps;
  StageTimes times;
  PlanStats stats;
  SupportPlane plane;
  bool partial = false;
};

template <class T, class F>
py::array_t<T> PerGrasp(const PyResult& r, F f) {
  py::array_t<T> a(static_cast<py::ssize_t>(r.grasps.size()));
  T* d = a.mutable_data();
  for (std::size_t k = 0; k < r.grasps.size(); ++k) d[k] = static_cast<T>(f(r.grasps[k]));
  return a;
}

py::array_t<double> Poses(const PyResult& r) {
  const py::ssize_t k = static_cast<py::ssize_t>(r.grasps.size());
  py::array_t<double> a({k, py::ssize_t{4}, py::ssize_t{4}});
  double* d = a.mutable_data();
  for (std::size_t g = 0; g < r.grasps.size(); ++g) {
    const auto& M = r.grasps[g].T_base_grasp.matrix();
    for (int row = 0; row < 4; ++row)
      for (int col = 0; col < 4; ++col) d[16 * g + 4 * static_cast<std::size_t>(row) + static_cast<std::size_t>(col)] = M(row, col);
  }
  return a;
}

py::array_t<double> Samples(const PyResult& r) {
  py::array_t<double> a({static_cast<py::ssize_t>(r.grasps.size()), py::ssize_t{3}});
  double* d = a.mutable_data();
  for (std::size_t g = 0; g < r.grasps.size(); ++g)
    for (int c = 0; c < 3; ++c) d[3 * g + static_cast<std::size_t>(c)] = r.grasps[g].sample_base[c];
  return a;
}

py::dict Times(const PyResult& r) {
  py::dict d;
  for (std::size_t s = 0; s < StageTimes::kStages; ++s) d[kStageNames[s]] = r.times.ms[s];
  d["total"] = r.times.total_ms;
  return d;
}

py::dict Stats(const PyResult& r) {
  const PlanStats& s = r.stats;
  py::dict d;
  d["points_in"] = s.points_in;
  d["points_kept"] = s.points_kept;
  d["plane_found"] = s.plane_found;
  d["plane_removed"] = s.plane_removed;
  d["samples"] = s.samples;
  d["candidates"] = s.candidates;
  d["projected"] = s.projected;
  d["scored"] = s.scored;
  d["extra_scored"] = s.extra_scored;
  return d;
}

py::object Plane(const PyResult& r) {
  if (!r.plane.valid) return py::none();
  py::dict d;
  d["normal_up"] = py::array_t<float>(3, r.plane.normal_up.data());
  d["offset_m"] = r.plane.offset_m;
  return d;
}

/// The Planner plus the adapter's reusable SoA buffer; one plan() at a time per object.
class PyPlanner {
 public:
  explicit PyPlanner(const PlannerConfig& cfg) : planner_(cfg) {}

  PyResult Plan(const py::handle& points, const py::handle& normals, const py::handle& T, const py::handle& viewpoint,
                const py::handle& deadline_ms, const py::handle& seed) {
    const PointsArg p = ParsePoints(points);
    std::optional<FloatArray> n;
    if (!normals.is_none()) n = FloatArg(normals, "normals", static_cast<py::ssize_t>(p.n), 3);
    std::optional<Isometry3> T_base_camera;
    if (!T.is_none()) T_base_camera = TransformArg(T, "T_base_camera");
    // Viewpoint: explicit, else the camera origin of T_base_camera, else a tongs.Cloud's, else 0.
    Vec3f vp = Vec3f::Zero();
    if (!viewpoint.is_none()) vp = Vec3Arg(viewpoint, "viewpoint");
    else if (T_base_camera) vp = T_base_camera->translation().cast<float>();
    else if (p.viewpoint) vp = *p.viewpoint;
    std::optional<double> ms;
    if (!deadline_ms.is_none()) {
      ms = deadline_ms.cast<double>();
      if (!std::isfinite(*ms) || *ms < 0) throw py::value_error("deadline_ms must be finite and >= 0, got " + std::to_string(*ms));
    }
    std::optional<uint64_t> call_seed;
    if (!seed.is_none()) call_seed = seed.cast<uint64_t>();

    PyResult out;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      Observation obs;
      obs.cloud = ObservationView(p, T_base_camera, buf_);
      obs.viewpoint = vp;
      // Normals are not used by the planner (it estimates its own, HCR'18 §3.1); they are checked
      // above so a malformed array is still an error, and are not copied.
      const Deadline dl = ms ? Deadline::In(*ms) : Deadline::Never();
      const Result& r = call_seed ? planner_.plan(obs, *call_seed, dl) : planner_.plan(obs, dl);
      out.grasps = r.grasps;
      out.times = r.times;
      out.stats = r.stats;
      out.plane = r.plane;
      out.partial = r.partial;
    }
    return out;
  }

  std::string ConfigYaml() const { return DumpConfig(planner_.config()); }
  const PlannerConfig& config() const { return planner_.config(); }

  PyCloud ProcessedCloud() {
    std::lock_guard<std::mutex> lock(mutex_);
    return ToPy(planner_.processed_cloud(), nullptr);
  }

 private:
  Planner planner_;
  SoaBuffer buf_;
  std::mutex mutex_;
};

/// config: None (defaults, as `tongs detect` without --config), a dict (as JSON text, which is
/// YAML, through ParseConfig: same errors as a file), or a path to a YAML file.
PlannerConfig ConfigArg(const py::handle& config) {
  if (config.is_none()) return ParseConfig("", "defaults");
  if (py::isinstance<py::dict>(config)) {
    const std::string text = py::module_::import("json").attr("dumps")(config, py::arg("allow_nan") = false).cast<std::string>();
    return ParseConfig(text, "config dict");
  }
  py::object fspath = py::module_::import("os").attr("fspath");
  std::string path;
  try {
    path = fspath(config).cast<std::string>();
  } catch (const py::error_already_set&) {
    throw py::type_error("config must be None, a dict or a path to a YAML file, got " +
                         py::str(py::type::of(config)).cast<std::string>());
  }
  return LoadConfigFile(path);
}

// ---------------------------------------------------------------------------------------------
// Drawing (tools/draw.h, compiled into this module).

cli::ViewCamera CameraArg(const py::handle& h) {
  if (!py::isinstance<py::dict>(h)) throw py::type_error("camera must be a dict (width, height, fx, fy, cx, cy, T_base_camera) or None");
  py::dict d = py::reinterpret_borrow<py::dict>(h);
  cli::ViewCamera c;
  for (auto key : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!d.contains(key)) throw py::value_error(std::string("camera is missing '") + key + "'");
  c.width = d["width"].cast<int>();
  c.height = d["height"].cast<int>();
  c.fx = d["fx"].cast<double>();
  c.fy = d["fy"].cast<double>();
  c.cx = d["cx"].cast<double>();
  c.cy = d["cy"].cast<double>();
  if (c.width <= 0 || c.height <= 0) throw py::value_error("camera width and height must be > 0");
  if (d.contains("T_base_camera")) c.T_base_camera = TransformArg(d["T_base_camera"], "camera['T_base_camera']");
  return c;
}

py::dict CameraDict(const cli::ViewCamera& c) {
  py::dict d;
  d["width"] = c.width;
  d["height"] = c.height;
  d["fx"] = c.fx;
  d["fy"] = c.fy;
  d["cx"] = c.cx;
  d["cy"] = c.cy;
  py::array_t<double> T({py::ssize_t{4}, py::ssize_t{4}});
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) T.mutable_at(r, k) = c.T_base_camera.matrix()(r, k);
  d["T_base_camera"] = T;
  return d;
}

Cloud CloudArg(const py::handle& points, const py::handle& normals, const py::handle& viewpoint) {
  const PointsArg p = ParsePoints(points);
  const std::vector<float> xyz = InterleavedCopy(p);
  std::vector<float> nxyz;
  if (!normals.is_none()) {
    const FloatArray n = FloatArg(normals, "normals", static_cast<py::ssize_t>(p.n), 3);
    nxyz.assign(n.data(), n.data() + 3 * p.n);
  }
  Vec3f vp = p.viewpoint.value_or(Vec3f::Zero());
  if (!viewpoint.is_none()) vp = Vec3Arg(viewpoint, "viewpoint");
  py::gil_scoped_release release;
  return CloudFromArrays(xyz, nxyz, vp);
}

Intrinsics IntrinsicsArg(const py::handle& h) {
  Intrinsics K;
  if (py::isinstance<py::dict>(h)) {
    py::dict d = py::reinterpret_borrow<py::dict>(h);
    K.fx = d["fx"].cast<double>();
    K.fy = d["fy"].cast<double>();
    K.cx = d["cx"].cast<double>();
    K.cy = d["cy"].cast<double>();
    return K;
  }
  const auto v = h.cast<std::vector<double>>();
  if (v.size() != 4) throw py::value_error("intrinsics must be (fx, fy, cx, cy) or a dict with those keys");
  K.fx = v[0];
  K.fy = v[1];
  K.cx = v[2];
  K.cy = v[3];
  return K;
}

void TranslateError(const Error& e) {
  switch (e.code()) {
    case ErrorCode::kInvalidInput: PyErr_SetString(PyExc_ValueError, e.what()); return;
    case ErrorCode::kIo: PyErr_SetString(PyExc_OSError, e.what()); return;
    default: PyErr_SetString(PyExc_RuntimeError, e.what()); return;
  }
}

}  // namespace
}  // namespace tongs::python

PYBIND11_MODULE(tongs, m) {
  using namespace tongs;
  using namespace tongs::python;
  m.doc() = "tongs: 6-DoF grasp detection in clutter (improved GPD, HCR'18), the C++ engine from Python";
  m.attr("__version__") = "0.1.0";

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      TranslateError(e);
    }
  });

  py::class_<PyCloud>(m, "Cloud", "A point cloud as numpy arrays (base frame, metres).")
      .def_readonly("points", &PyCloud::points, "(N, 3) float32 [m]")
      .def_readonly("normals", &PyCloud::normals, "(N, 3) float32 or None")
      .def_readonly("viewpoint", &PyCloud::viewpoint, "(3,) float32 sensor origin [m]")
      .def_readonly("width", &PyCloud::width)
      .def_readonly("height", &PyCloud::height)
      .def_readonly("points_in_file", &PyCloud::points_in_file)
      .def_readonly("dropped_non_finite", &PyCloud::dropped_non_finite)
      .def_readonly("source_index", &PyCloud::source_index, "(N,) uint32 index in the file, or None")
      .def("__len__", [](const PyCloud& c) { return c.points.shape(0); })
      .def("__repr__", [](const PyCloud& c) { return "<tongs.Cloud " + std::to_string(c.points.shape(0)) + " points>"; });

  py::class_<PyResult>(m, "Result", "The ranked grasps of one plan() call (best first), as numpy arrays.")
      .def_property_readonly("poses", &Poses, "(K, 4, 4) float64 T_base_grasp (columns: approach, binormal, axis; origin: palm centre)")
      .def_property_readonly("widths", [](const PyResult& r) { return PerGrasp<double>(r, [](const Grasp& g) { return g.width_m; }); }, "(K,) float64 [m]")
      .def_property_readonly("depths", [](const PyResult& r) { return PerGrasp<double>(r, [](const Grasp& g) { return g.depth_m; }); }, "(K,) float64 [m]")
      .def_property_readonly("finger_lengths", [](const PyResult& r) { return PerGrasp<double>(r, [](const Grasp& g) { return g.finger_length_m; }); }, "(K,) float64 [m]")
      .def_property_readonly("scores", [](const PyResult& r) { return PerGrasp<float>(r, [](const Grasp& g) { return g.score; }); }, "(K,) float32 S (HCR'18 Eq. 1)")
      .def_property_readonly("score_cnn", [](const PyResult& r) { return PerGrasp<float>(r, [](const Grasp& g) { return g.score_cnn; }); }, "(K,) float32 S_cnn")
      .def_property_readonly("score_cluster", [](const PyResult& r) { return PerGrasp<float>(r, [](const Grasp& g) { return g.score_cluster; }); }, "(K,) float32 S_k")
      .def_property_readonly("clusters", [](const PyResult& r) { return PerGrasp<int32_t>(r, [](const Grasp& g) { return g.cluster; }); }, "(K,) int32 cluster id or -1")
      .def_property_readonly("flags", [](const PyResult& r) { return PerGrasp<uint8_t>(r, [](const Grasp& g) { return g.flags; }); }, "(K,) uint8 cand::Flags")
      .def_property_readonly("samples", &Samples, "(K, 3) float64 sample point of each grasp [m]")
      .def_property_readonly("times", &Times, "stage wall times [ms] by stage name, plus 'total'")
      .def_property_readonly("stats", &Stats, "counts of the call")
      .def_property_readonly("plane", &Plane, "support plane {normal_up, offset_m} or None")
      .def_readonly("partial", &PyResult::partial, "the deadline cut the pipeline short")
      .def("__len__", [](const PyResult& r) { return r.grasps.size(); })
      .def("__repr__", [](const PyResult& r) {
        return "<tongs.Result " + std::to_string(r.grasps.size()) + " grasps, " + std::to_string(r.times.total_ms) + " ms" +
               (r.partial ? ", partial" : "") + ">";
      });

  py::class_<PyPlanner>(m, "Planner", "The grasp planner: one view in, ranked 6-DoF grasps out.")
      .def(py::init([](const py::object& config) { return std::make_unique<PyPlanner>(ConfigArg(config)); }),
           py::arg("config") = py::none(),
           "config: None (defaults), a dict (same keys as the YAML file) or a path to a YAML file.")
      .def("plan", &PyPlanner::Plan, py::arg("points"), py::arg("normals") = py::none(),
           py::arg("T_base_camera") = py::none(), py::arg("viewpoint") = py::none(), py::arg("deadline_ms") = py::none(),
           py::arg("seed") = py::none(),
           "points: (N, 3) float32 C-contiguous, or (x, y, z) of (N,) float32 arrays (zero copy), or a tongs.Cloud;\n"
           "in the base frame, or in the camera frame when T_base_camera (4, 4) is given. viewpoint: camera origin in\n"
           "the base frame (default: T_base_camera's translation, a Cloud's viewpoint, else 0). normals are checked\n"
           "and ignored (the planner estimates its own). seed: this call's random draws (default: the config's seed).\n"
           "The GIL is released while planning.")
      .def("processed_cloud", &PyPlanner::ProcessedCloud, "the preprocessed cloud of the last call (with normals)")
      .def_property_readonly("config_yaml", &PyPlanner::ConfigYaml, "the effective config as YAML")
      .def_property_readonly("mode", [](const PyPlanner& p) { return std::string(EnumName(kModeNames, p.config().mode)); });

  m.def("has_default_model", [] { return !EmbeddedDefaultModel().empty(); },
        "whether this build embeds the project's default model (else give model.path or model.gpd_params_dir)");

  m.def("read_cloud",
        [](const py::object& path, const py::object& T_base_file, const py::object& intrinsics, bool read_normals,
           double png_depth_scale_m) {
          ReadOptions o;
          if (!T_base_file.is_none()) o.T_base_file = TransformArg(T_base_file, "T_base_file");
          if (!intrinsics.is_none()) o.intrinsics = IntrinsicsArg(intrinsics);
          o.read_normals = read_normals;
          o.png_depth_scale_m = png_depth_scale_m;
          const std::string p = py::module_::import("os").attr("fspath")(path).cast<std::string>();
          ReadInfo info;
          Cloud c;
          {
            py::gil_scoped_release release;
            c = ReadCloud(p, o, &info);
          }
          return ToPy(c, &info);
        },
        py::arg("path"), py::arg("T_base_file") = py::none(), py::arg("intrinsics") = py::none(),
        py::arg("read_normals") = true, py::arg("png_depth_scale_m") = 0.001,
        "Reads a PCD, PLY or depth image (.png/.npy, with intrinsics (fx, fy, cx, cy)); non-finite points dropped.");

  m.def("read_depth_image",
        [](const py::object& path, double png_depth_scale_m) {
          const std::string p = py::module_::import("os").attr("fspath")(path).cast<std::string>();
          DepthImage d;
          {
            py::gil_scoped_release release;
            d = ReadDepthImage(p, png_depth_scale_m);
          }
          return py::array_t<float>({py::ssize_t{d.height}, py::ssize_t{d.width}}, d.depth_m.data());
        },
        py::arg("path"), py::arg("png_depth_scale_m") = 0.001, "Depth image (H, W) float32 [m] from a 16-bit PNG or .npy.");

  m.def("cloud_from_depth",
        [](const py::object& depth, const py::object& intrinsics, const py::object& T_base_camera) {
          py::array a = AsArray(depth, "depth");
          CheckDtype(a, "depth", py::dtype::of<float>(), "float32");
          if (a.ndim() != 2) throw py::value_error("depth must have shape (H, W), got " + ShapeString(a));
          CheckContiguous(a, "depth");
          DepthImage d;
          d.height = static_cast<int>(a.shape(0));
          d.width = static_cast<int>(a.shape(1));
          const float* src = static_cast<const float*>(a.data());
          d.depth_m.assign(src, src + a.size());
          const Intrinsics K = IntrinsicsArg(intrinsics);
          const Isometry3 T = T_base_camera.is_none() ? Isometry3::Identity() : TransformArg(T_base_camera, "T_base_camera");
          ReadInfo info;
          Cloud c;
          {
            py::gil_scoped_release release;
            c = CloudFromDepth(d, K, T, &info);
          }
          return ToPy(c, &info);
        },
        py::arg("depth"), py::arg("intrinsics"), py::arg("T_base_camera") = py::none(),
        "Back-projects a (H, W) float32 depth image [m] through (fx, fy, cx, cy) into the base frame.");

  m.def("write_cloud",
        [](const py::object& path, const py::object& points, const py::object& normals, const py::object& viewpoint) {
          const std::string p = py::module_::import("os").attr("fspath")(path).cast<std::string>();
          const Cloud c = CloudArg(points, normals, viewpoint);
          py::gil_scoped_release release;
          WriteCloud(c, p);
        },
        py::arg("path"), py::arg("points"), py::arg("normals") = py::none(), py::arg("viewpoint") = py::none(),
        "Writes .pcd (binary_compressed) or .ply (binary) with the viewpoint.");

  m.def("demo_cloud",
        [](uint64_t seed) {
          Cloud c;
          {
            py::gil_scoped_release release;
            c = DemoCloud(seed);
          }
          PyCloud p = ToPy(c, nullptr);
          return py::make_tuple(p.points, p.viewpoint);
        },
        py::arg("seed") = 1, "The demo scene of `tongs detect` (seeded pile on a table): (points (N, 3), viewpoint (3,)).");

  m.def("demo_frame",
        [](uint64_t seed) {
          DemoFrame f;
          {
            py::gil_scoped_release release;
            f = MakeDemoFrame(seed);
          }
          PyCloud p = ToPy(f.render.cloud, nullptr);
          const cli::ViewCamera cam = cli::ViewThrough(f.render.intrinsics, f.render.T_base_camera);
          py::dict d;
          d["points"] = p.points;
          d["viewpoint"] = p.viewpoint;
          d["camera"] = CameraDict(cam);
          d["depth"] = py::array_t<float>({py::ssize_t{f.render.depth.height}, py::ssize_t{f.render.depth.width}},
                                          f.render.depth.depth_m.data());
          d["labels"] = py::array_t<uint32_t>(static_cast<py::ssize_t>(f.render.cloud_label.size()), f.render.cloud_label.data());
          return d;
        },
        py::arg("seed") = 1, "The demo frame: dict(points, viewpoint, camera (for draw), depth (H, W), labels (N,)).");

  m.def("fit_camera",
        [](const py::object& points, const py::object& viewpoint, int width, int height) {
          const Cloud c = CloudArg(points, py::none(), viewpoint);
          return CameraDict(cli::FitCamera(c, width, height));
        },
        py::arg("points"), py::arg("viewpoint") = py::none(), py::arg("width") = 640, py::arg("height") = 480,
        "A camera at the viewpoint looking at the centroid, every point in view (the default of draw()).");

  m.def("draw",
        [](const py::object& png_path, const py::object& points, const py::object& result, const py::object& camera,
           const py::object& viewpoint, const py::object& normals, int max_grasps, const std::string& title,
           double half_opening_m) {
          const std::string p = py::module_::import("os").attr("fspath")(png_path).cast<std::string>();
          const Cloud c = CloudArg(points, normals, viewpoint);
          std::vector<Grasp> grasps;
          if (!result.is_none()) grasps = result.cast<const PyResult&>().grasps;
          const std::optional<cli::ViewCamera> cam = camera.is_none() ? std::nullopt : std::optional(CameraArg(camera));
          cli::DrawOptions opt;
          opt.max_grasps = max_grasps;
          opt.title = title;
          opt.half_opening_m = half_opening_m;
          py::gil_scoped_release release;
          cli::DrawScene(p, c, cam ? *cam : cli::FitCamera(c), grasps, opt);
        },
        py::arg("png_path"), py::arg("points"), py::arg("result") = py::none(), py::arg("camera") = py::none(),
        py::arg("viewpoint") = py::none(), py::arg("normals") = py::none(), py::arg("max_grasps") = 10,
        py::arg("title") = "", py::arg("half_opening_m") = 0.055,
        "Draws the cloud and the best grasps (red to green by score, best labelled 1) into a PNG.");

  m.def("_observation_pointers",
        [](const py::object& points, const py::object& T_base_camera) {
          // Testing hook: the x/y/z addresses the Observation of plan() would get (same conversion).
          const PointsArg p = ParsePoints(points);
          std::optional<Isometry3> T;
          if (!T_base_camera.is_none()) T = TransformArg(T_base_camera, "T_base_camera");
          SoaBuffer buf;
          const CloudView v = ObservationView(p, T, buf);
          return py::make_tuple(reinterpret_cast<std::uintptr_t>(v.x), reinterpret_cast<std::uintptr_t>(v.y),
                                reinterpret_cast<std::uintptr_t>(v.z));
        },
        py::arg("points"), py::arg("T_base_camera") = py::none());
}
