// Shared pieces of the `posevote` Python extension (python/src/*.cc): the exception types, the
// numpy ↔ Eigen/OpenCV conversions with argument-naming errors, and the process-wide plugin
// registry.
//
// Conventions of the binding:
//   - Inputs are numpy arrays (or anything numpy.asarray accepts) of float32 or float64, in any
//     memory order. Votes that are float32 with packed rows are viewed where they are (VoteArrays);
//     every other input is read exactly once, straight into the storage of posevote's types (Eigen
//     matrices): a memcpy when the array is float32 and C-contiguous, a strided loop otherwise. No
//     intermediate copy is made.
//   - Shape and dtype problems raise ValueError / TypeError naming the argument and what was
//     expected; a posevote Status that is not OK raises posevote.Error's subclass of its code
//     with posevote's message.
//   - Every call that takes time releases the GIL after the inputs are read into C++ storage.
// No LibTorch header is included anywhere in the module.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <shared_mutex>
#include <string>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/geometry/types.h"
#include "posevote/pipeline/types.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::python {

namespace py = pybind11;

// --- Errors ------------------------------------------------------------------------------------

// Thrown by binding code for a non-OK Status; translated to the posevote exception of its code.
struct StatusError {
  util::Status status;
  std::vector<std::string> diagnostics;  // config problems, one line each (ConfigError)
  bool config = false;
};

[[noreturn]] void ThrowStatus(const util::Status& status);
[[noreturn]] void ThrowDiagnostics(const util::Diagnostics& diagnostics, const std::string& what);
// Creates posevote.Error and its subclasses in `m` and registers the translator.
void RegisterExceptions(py::module_& m);

template <typename T>
T ValueOrThrow(util::Result<T> result) {
  if (!result.ok()) ThrowStatus(result.status());
  return std::move(result).value();
}
inline void OkOrThrow(const util::Status& status) {
  if (!status.ok()) ThrowStatus(status);
}

// --- numpy arrays ------------------------------------------------------------------------------

// A read-only view of a float32/float64 numpy array of any strides. Holding it keeps the array
// alive; Get() may be called without the GIL.
class FloatArray {
 public:
  // Converts with numpy.asarray (no dtype change) and checks the dtype. `name` is the argument's
  // name for messages.
  FloatArray(const py::handle& object, std::string name);
  const std::string& name() const { return name_; }
  int ndim() const { return static_cast<int>(shape_.size()); }
  py::ssize_t shape(int axis) const { return shape_[axis]; }
  std::string ShapeString() const;  // "(2000, 3)"
  bool is_float32() const { return float32_; }
  // Element at a multi-index (up to 3 axes).
  double Get(py::ssize_t i) const { return Load(data_ + i * strides_[0]); }
  double Get(py::ssize_t i, py::ssize_t j) const { return Load(data_ + i * strides_[0] + j * strides_[1]); }
  double Get(py::ssize_t i, py::ssize_t j, py::ssize_t k) const {
    return Load(data_ + i * strides_[0] + j * strides_[1] + k * strides_[2]);
  }
  // True when the last `axes` axes are float32 and C-contiguous (memcpy-able).
  bool Float32Contiguous() const;
  const char* data() const { return data_; }
  py::ssize_t stride(int axis) const { return strides_[axis]; }

  [[noreturn]] void ShapeError(const std::string& expected) const;
  // Requires ndim == n and, per axis, the size (−1 = any).
  void RequireShape(std::initializer_list<py::ssize_t> shape, const std::string& expected) const;
  // ValueError unless every element is finite.
  void RequireFinite() const;

 private:
  double Load(const char* p) const {
    if (float32_) {
      float v;
      std::memcpy(&v, p, sizeof v);
      return v;
    }
    double v;
    std::memcpy(&v, p, sizeof v);
    return v;
  }
  py::array array_;
  std::string name_;
  const char* data_ = nullptr;
  std::vector<py::ssize_t> shape_, strides_;
  bool float32_ = true;
};

// N × 3 rows of `a` (shape (N, 3)) into float / double points.
Points3f ToPoints3f(const FloatArray& a);
Points3d ToPoints3d(const FloatArray& a);
// ToPoints3f into `out`, and rows [field] of an (F, M, 3) array into an M × 3 `out` (resized;
// its storage is kept when it has the size already).
void ReadPoints3f(const FloatArray& a, Points3f& out);
void ReadFieldPoints3f(const FloatArray& a, py::ssize_t field, Points3f& out);
Eigen::Matrix3d ToMatrix3d(const py::handle& object, const std::string& name);
Eigen::Vector3d ToVector3d(const py::handle& object, const std::string& name);
std::vector<double> ToDoubleVector(const py::handle& object, const std::string& name);
// A pose given as a 4×4 (or 3×4) matrix, or as (R, t).
geometry::Rigid3d ToRigid(const py::handle& rotation, const py::handle& translation, const std::string& name);
// fx, fy, cx, cy from a 3×3 intrinsic matrix; width/height as given.
geometry::CameraIntrinsics ToCamera(const py::handle& k, int width, int height, const std::string& name);

// The votes of one object from numpy: points (M, 3); offsets (F, M, 3) or (M, 3) for one field;
// confidences (F, M), (F, M, 1), (M,) for one field, or None. Check() reads the shapes and dtypes
// with the GIL held (it may convert sequences; errors are Python exceptions). Fill() then makes
// the VoteInput a view of the arrays' memory (pipeline::VoteView, no copy) when every array is
// float32 with each field's rows packed (C-contiguous, or fields sliced from a larger array), else
// reads each array once into the VoteInput's own matrices. Fill touches no Python object: call it
// without the GIL; the VoteArrays must outlive every use of a viewing VoteInput.
struct VoteArrays {
  FloatArray points, offsets;
  std::optional<FloatArray> confidences;
  py::ssize_t m = 0, fields = 0;
  bool single = false, flat = false, two = false;
  bool offsets_have_magnitude = true;
  int obj_id = 0;

  static VoteArrays Check(const py::handle& points_object, const py::handle& offsets_object,
                          const py::handle& confidences_object, bool offsets_have_magnitude, int obj_id);
  bool Viewable() const;
  void Fill(pipeline::VoteInput& in) const;
};

// Owned numpy copies.
py::array_t<double> ToNumpy(const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& m);
py::array_t<double> ToNumpy(const Points3d& m);
py::array_t<float> ToNumpy(const Points3f& m);
py::array_t<double> ToNumpy(const Eigen::Matrix3d& m);
py::array_t<double> ToNumpy(const Eigen::Vector3d& v);
py::array ToNumpy(const cv::Mat& image);  // uint8 (H, W[, C]), uint16, int32, float32, float64
py::array_t<double> PoseMatrix(const geometry::Rigid3d& pose);  // 4 × 4

// A cv::Mat over a numpy image: shared when the layout allows (rows of packed pixels), else a
// copy. `type` is the wanted OpenCV type (CV_8UC3, CV_32FC1, CV_32SC1).
cv::Mat ToMat(const py::handle& object, int type, const std::string& name);

// --- Python values → config nodes ---------------------------------------------------------------

// bool, int, float, str, None, list/tuple, dict → a config node (marks "<python>").
config::ConfigNode ToConfigNode(const py::handle& value, const std::string& path);
config::ConfigNode KwargsToNode(const py::kwargs& kwargs);
py::object FromConfigNode(const config::ConfigNode& node);

// --- The plugin registry -------------------------------------------------------------------------

// One registry for the process, filled on first use from the search path (POSEVOTE_PLUGIN_PATH,
// the build tree's plugin folder, the install prefix's). Readers take the shared lock; loading
// more libraries (a config's plugin_path) takes the exclusive one, as plugin::Loader requires.
struct Runtime {
  std::shared_mutex mutex;
  plugin::Loader loader;
  plugin::Registry registry;
  util::Status load_status;  // failures of the first load (libraries that did not load)
  bool loaded = false;
};
Runtime& GetRuntime();  // loads on first call (holding the exclusive lock)

// Creates a configured plugin of Interface from keyword params (validated by its schema; a bad
// param raises ConfigError with every problem). Instances are cached by (key, resolved params)
// and shared: plugins are immutable and their methods thread-safe.
template <typename Interface>
std::shared_ptr<const Interface> GetPlugin(const std::string& key, const py::kwargs& params);

// Per-call results as Python-visible types.
struct KeypointsResult {
  pipeline::Keypoints keypoints;
};

}  // namespace posevote::python
