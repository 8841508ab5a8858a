#include "common.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>

#include "posevote/pipeline/interfaces.h"

namespace posevote::python {

// --- Errors ------------------------------------------------------------------------------------

namespace {

// posevote.Error and one subclass per StatusCode (created in RegisterExceptions).
std::map<util::StatusCode, PyObject*>& ExceptionTypes() {
  static auto* types = new std::map<util::StatusCode, PyObject*>();
  return *types;
}
PyObject*& ConfigErrorType() {
  static PyObject* type = nullptr;
  return type;
}
PyObject*& BaseErrorType() {
  static PyObject* type = nullptr;
  return type;
}

PyObject* NewException(py::module_& m, const char* name, PyObject* bases, const char* doc) {
  const std::string qualified = std::string("posevote.") + name;
  PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases, nullptr);
  if (type == nullptr) throw py::error_already_set();
  m.add_object(name, py::handle(type));
  return type;
}

}  // namespace

void ThrowStatus(const util::Status& status) {
  throw StatusError{status, {}, false};
}

void ThrowDiagnostics(const util::Diagnostics& diagnostics, const std::string& what) {
  StatusError error;
  std::vector<std::string> lines;
  for (const util::Diagnostic& d : diagnostics.entries()) {
    if (d.severity != util::Severity::kError) continue;
    // Keyword params have no file position: "path: message" then.
    lines.push_back(d.mark.file == "<python>" || d.mark.file.empty() ? (d.path.empty() ? d.message : d.path + ": " + d.message)
                                                                      : d.ToString());
  }
  std::string message = what;
  for (const std::string& line : lines) message += "\n" + line;
  error.status = util::InvalidArgument(message);
  error.diagnostics = std::move(lines);
  error.config = true;
  throw error;
}

void RegisterExceptions(py::module_& m) {
  PyObject* base = NewException(m, "Error", PyExc_RuntimeError,
                                "Base of every posevote error; .code is the posevote status code name.");
  BaseErrorType() = base;
  auto sub = [&](util::StatusCode code, const char* name, PyObject* builtin, const char* doc) {
    PyObject* bases = builtin != nullptr ? PyTuple_Pack(2, base, builtin) : PyTuple_Pack(1, base);
    PyObject* type = NewException(m, name, bases, doc);
    Py_DECREF(bases);
    ExceptionTypes()[code] = type;
    return type;
  };
  using C = util::StatusCode;
  PyObject* invalid = sub(C::kInvalidArgument, "InvalidArgumentError", PyExc_ValueError,
                          "A value out of its domain (posevote kInvalidArgument).");
  sub(C::kNotFound, "NotFoundError", PyExc_LookupError, "A file, key, plugin or object that does not exist.");
  sub(C::kParseError, "ParseError", PyExc_ValueError, "A file exists but cannot be parsed.");
  sub(C::kIoError, "IoError", PyExc_OSError, "Reading or writing failed.");
  sub(C::kAbiMismatch, "AbiMismatchError", nullptr, "A plugin library built against another framework ABI.");
  sub(C::kAlreadyExists, "AlreadyExistsError", nullptr, "A duplicate key.");
  sub(C::kFailedPrecondition, "FailedPreconditionError", nullptr, "Valid inputs that cannot feed this stage.");
  sub(C::kDegenerate, "DegenerateError", nullptr, "Valid data that carries too little information.");
  sub(C::kInternal, "InternalError", nullptr, "An unexpected failure inside posevote.");
  PyObject* config_bases = PyTuple_Pack(1, invalid);
  ConfigErrorType() = NewException(m, "ConfigError", config_bases,
                                    "A config or params problem; .diagnostics lists every problem, one line each "
                                    "(FILE:LINE:COL: error: path: message).");
  Py_DECREF(config_bases);

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const StatusError& e) {
      PyObject* type = e.config ? ConfigErrorType() : nullptr;
      if (type == nullptr) {
        auto it = ExceptionTypes().find(e.status.code());
        type = it != ExceptionTypes().end() ? it->second : BaseErrorType();
      }
      py::object instance = py::reinterpret_steal<py::object>(
          PyObject_CallFunction(type, "s", e.status.message().c_str()));
      if (!instance) return;  // the call set an error
      instance.attr("code") = py::str(std::string(util::StatusCodeName(e.status.code())));
      py::list diagnostics;
      for (const std::string& line : e.diagnostics) diagnostics.append(line);
      instance.attr("diagnostics") = diagnostics;
      PyErr_SetObject(type, instance.ptr());
    }
  });
}

// --- numpy arrays ------------------------------------------------------------------------------

FloatArray::FloatArray(const py::handle& object, std::string name) : name_(std::move(name)) {
  if (object.is_none()) throw py::type_error(name_ + ": expected a float32 or float64 array, got None");
  py::array array = py::reinterpret_borrow<py::object>(object).cast<py::array>();
  if (!py::isinstance<py::array>(object)) {
    // Lists and other sequences: numpy's own conversion (float64 for numbers).
    array = py::module_::import("numpy").attr("asarray")(object);
  }
  const py::dtype dtype = array.dtype();
  if (dtype.kind() != 'f' || (dtype.itemsize() != 4 && dtype.itemsize() != 8)) {
    throw py::type_error(name_ + ": expected a float32 or float64 array, got dtype " +
                         py::str(static_cast<py::object>(dtype)).cast<std::string>());
  }
  // numpy.dtype.isnative without a Python call: '=' native, '|' not applicable, or the host's own.
  const char order = dtype.byteorder();
  if (order != '=' && order != '|' && order != (std::endian::native == std::endian::little ? '<' : '>')) {
    throw py::type_error(name_ + ": expected native byte order, got dtype " +
                         py::str(static_cast<py::object>(dtype)).cast<std::string>());
  }
  float32_ = dtype.itemsize() == 4;
  array_ = array;
  data_ = static_cast<const char*>(array_.data());
  for (py::ssize_t a = 0; a < array_.ndim(); ++a) {
    shape_.push_back(array_.shape(a));
    strides_.push_back(array_.strides(a));
  }
}

std::string FloatArray::ShapeString() const {
  std::ostringstream os;
  os << "(";
  for (std::size_t a = 0; a < shape_.size(); ++a) os << (a ? ", " : "") << shape_[a];
  if (shape_.size() == 1) os << ",";
  os << ")";
  return os.str();
}

bool FloatArray::Float32Contiguous() const {
  if (!float32_) return false;
  py::ssize_t expected = 4;
  for (int a = ndim() - 1; a >= 0; --a) {
    if (shape_[a] > 1 && strides_[a] != expected) return false;
    expected *= shape_[a];
  }
  return true;
}

void FloatArray::ShapeError(const std::string& expected) const {
  throw py::value_error(name_ + ": expected " + expected + ", got shape " + ShapeString());
}

void FloatArray::RequireShape(std::initializer_list<py::ssize_t> shape, const std::string& expected) const {
  if (static_cast<std::size_t>(ndim()) != shape.size()) ShapeError(expected);
  int a = 0;
  for (py::ssize_t s : shape) {
    if (s >= 0 && shape_[a] != s) ShapeError(expected);
    ++a;
  }
}

void FloatArray::RequireFinite() const {
  const py::ssize_t n = array_.size();
  if (n == 0) return;
  // Walk every element through its multi-index (any strides).
  std::vector<py::ssize_t> index(shape_.size(), 0);
  for (py::ssize_t e = 0; e < n; ++e) {
    const char* p = data_;
    for (std::size_t a = 0; a < shape_.size(); ++a) p += index[a] * strides_[a];
    if (!std::isfinite(Load(p))) throw py::value_error(name_ + ": expected finite values, found NaN or infinity");
    for (int a = static_cast<int>(shape_.size()) - 1; a >= 0; --a) {
      if (++index[a] < shape_[a]) break;
      index[a] = 0;
    }
  }
}

namespace {
template <typename Matrix>
void ReadRows3(const FloatArray& a, const char* base, py::ssize_t rows, py::ssize_t row_stride, py::ssize_t col_stride,
               Matrix& out) {
  out.resize(rows, 3);  // no reallocation when the size is unchanged
  using Scalar = typename Matrix::Scalar;
  if constexpr (std::is_same_v<Scalar, float>) {
    if (a.is_float32() && col_stride == 4 && row_stride == 12) {
      if (rows > 0) std::memcpy(out.data(), base, static_cast<std::size_t>(rows) * 12);
      return;
    }
  }
  for (py::ssize_t i = 0; i < rows; ++i) {
    for (py::ssize_t j = 0; j < 3; ++j) {
      const char* p = base + i * row_stride + j * col_stride;
      if (a.is_float32()) {
        float v;
        std::memcpy(&v, p, 4);
        out(i, j) = static_cast<Scalar>(v);
      } else {
        double v;
        std::memcpy(&v, p, 8);
        out(i, j) = static_cast<Scalar>(v);
      }
    }
  }
}
}  // namespace

void ReadPoints3f(const FloatArray& a, Points3f& out) {
  a.RequireShape({-1, 3}, "an (N, 3) array");
  ReadRows3(a, a.data(), a.shape(0), a.stride(0), a.stride(1), out);
}
void ReadFieldPoints3f(const FloatArray& a, py::ssize_t field, Points3f& out) {
  ReadRows3(a, a.data() + field * a.stride(0), a.shape(1), a.stride(1), a.stride(2), out);
}
Points3f ToPoints3f(const FloatArray& a) {
  Points3f out;
  ReadPoints3f(a, out);
  return out;
}
Points3d ToPoints3d(const FloatArray& a) {
  a.RequireShape({-1, 3}, "an (N, 3) array");
  Points3d out;
  ReadRows3(a, a.data(), a.shape(0), a.stride(0), a.stride(1), out);
  return out;
}


Eigen::Matrix3d ToMatrix3d(const py::handle& object, const std::string& name) {
  FloatArray a(object, name);
  a.RequireShape({3, 3}, "a 3×3 matrix");
  a.RequireFinite();
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = a.Get(i, j);
  return m;
}

Eigen::Vector3d ToVector3d(const py::handle& object, const std::string& name) {
  FloatArray a(object, name);
  Eigen::Vector3d v;
  if (a.ndim() == 1 && a.shape(0) == 3) {
    for (int i = 0; i < 3; ++i) v[i] = a.Get(i);
  } else if (a.ndim() == 2 && a.shape(0) == 3 && a.shape(1) == 1) {
    for (int i = 0; i < 3; ++i) v[i] = a.Get(i, 0);
  } else {
    a.ShapeError("a 3-vector, shape (3,) or (3, 1)");
  }
  a.RequireFinite();
  return v;
}

std::vector<double> ToDoubleVector(const py::handle& object, const std::string& name) {
  FloatArray a(object, name);
  if (a.ndim() != 1) a.ShapeError("a 1-D array");
  std::vector<double> out(a.shape(0));
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out[i] = a.Get(i);
  return out;
}

geometry::Rigid3d ToRigid(const py::handle& rotation, const py::handle& translation, const std::string& name) {
  geometry::Rigid3d pose;
  if (translation.is_none()) {
    FloatArray a(rotation, name);
    if (a.ndim() != 2 || (a.shape(0) != 3 && a.shape(0) != 4) || a.shape(1) != 4) {
      a.ShapeError("a 4×4 or 3×4 pose matrix (or R and t)");
    }
    a.RequireFinite();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) pose.rotation(i, j) = a.Get(i, j);
      pose.translation[i] = a.Get(i, 3);
    }
    return pose;
  }
  pose.rotation = ToMatrix3d(rotation, name + " rotation");
  pose.translation = ToVector3d(translation, name + " translation");
  return pose;
}

geometry::CameraIntrinsics ToCamera(const py::handle& k, int width, int height, const std::string& name) {
  const Eigen::Matrix3d m = ToMatrix3d(k, name);
  if (!(m(0, 0) > 0) || !(m(1, 1) > 0)) throw py::value_error(name + ": expected positive focal lengths K[0,0], K[1,1]");
  geometry::CameraIntrinsics camera;
  camera.fx = m(0, 0);
  camera.fy = m(1, 1);
  camera.cx = m(0, 2);
  camera.cy = m(1, 2);
  camera.width = width;
  camera.height = height;
  return camera;
}

py::array_t<double> ToNumpy(
    const Eigen::Ref<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>& m) {
  py::array_t<double> out({m.rows(), m.cols()});
  auto r = out.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) r(i, j) = m(i, j);
  return out;
}
py::array_t<double> ToNumpy(const Points3d& m) {
  py::array_t<double> out({m.rows(), Eigen::Index{3}});
  if (m.size() > 0) std::memcpy(out.mutable_data(), m.data(), sizeof(double) * m.size());
  return out;
}
py::array_t<float> ToNumpy(const Points3f& m) {
  py::array_t<float> out({m.rows(), Eigen::Index{3}});
  if (m.size() > 0) std::memcpy(out.mutable_data(), m.data(), sizeof(float) * m.size());
  return out;
}
py::array_t<double> ToNumpy(const Eigen::Matrix3d& m) {
  py::array_t<double> out({3, 3});
  auto r = out.mutable_unchecked<2>();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m(i, j);
  return out;
}
py::array_t<double> ToNumpy(const Eigen::Vector3d& v) {
  py::array_t<double> out(3);
  for (int i = 0; i < 3; ++i) out.mutable_at(i) = v[i];
  return out;
}
py::array_t<double> PoseMatrix(const geometry::Rigid3d& pose) {
  const Eigen::Matrix4d m = pose.ToMatrix();
  py::array_t<double> out({4, 4});
  auto r = out.mutable_unchecked<2>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) r(i, j) = m(i, j);
  return out;
}

py::array ToNumpy(const cv::Mat& image) {
  if (image.empty()) return py::array_t<float>(std::vector<py::ssize_t>{0, 0});
  py::dtype dtype;
  switch (image.depth()) {
    case CV_8U: dtype = py::dtype::of<std::uint8_t>(); break;
    case CV_16U: dtype = py::dtype::of<std::uint16_t>(); break;
    case CV_32S: dtype = py::dtype::of<std::int32_t>(); break;
    case CV_32F: dtype = py::dtype::of<float>(); break;
    case CV_64F: dtype = py::dtype::of<double>(); break;
    default: ThrowStatus(util::Internal("image of an unsupported OpenCV depth"));
  }
  std::vector<py::ssize_t> shape = {image.rows, image.cols};
  if (image.channels() > 1) shape.push_back(image.channels());
  py::array out(dtype, shape);
  const std::size_t row_bytes = image.cols * image.elemSize();
  auto* dst = static_cast<char*>(out.mutable_data());
  for (int r = 0; r < image.rows; ++r) std::memcpy(dst + r * row_bytes, image.ptr(r), row_bytes);
  return out;
}

cv::Mat ToMat(const py::handle& object, int type, const std::string& name) {
  if (object.is_none()) throw py::type_error(name + ": expected an image array, got None");
  py::array array = py::module_::import("numpy").attr("asarray")(object);
  const int channels = CV_MAT_CN(type);
  const int depth = CV_MAT_DEPTH(type);
  const bool shape_ok = channels == 1 ? array.ndim() == 2 : (array.ndim() == 3 && array.shape(2) == channels);
  if (!shape_ok) {
    std::ostringstream os;
    for (py::ssize_t a = 0; a < array.ndim(); ++a) os << (a ? ", " : "") << array.shape(a);
    throw py::value_error(name + ": expected " + (channels == 1 ? std::string("an (H, W) image") : "an (H, W, " + std::to_string(channels) + ") image") +
                          ", got shape (" + os.str() + ")");
  }
  if (array.shape(0) == 0 || array.shape(1) == 0) throw py::value_error(name + ": the image is empty");
  const py::dtype want = depth == CV_8U    ? py::dtype::of<std::uint8_t>()
                         : depth == CV_32S ? py::dtype::of<std::int32_t>()
                                           : py::dtype::of<float>();
  if (!array.dtype().is(want)) {
    const char kind = array.dtype().kind();
    const bool convertible = depth == CV_32F ? (kind == 'f' || kind == 'u' || kind == 'i')
                             : depth == CV_32S ? (kind == 'u' || kind == 'i')
                                               : false;
    if (!convertible) {
      throw py::type_error(name + ": expected dtype " + py::str(static_cast<py::object>(want)).cast<std::string>() +
                           ", got " + py::str(static_cast<py::object>(array.dtype())).cast<std::string>());
    }
    array = array.attr("astype")(want);
  }
  const int rows = static_cast<int>(array.shape(0)), cols = static_cast<int>(array.shape(1));
  const py::ssize_t elem = static_cast<py::ssize_t>(CV_ELEM_SIZE(type));
  const py::ssize_t channel_bytes = elem / channels;
  const bool packed = array.strides(1) == elem && (channels == 1 || array.strides(2) == channel_bytes) &&
                      array.strides(0) >= cols * elem && array.strides(0) % channel_bytes == 0;
  if (packed) {
    // Shares the buffer when it is the caller's array (the caller keeps `object` alive while the
    // Mat is used); an array made here by conversion dies with this call, so its pixels are copied.
    cv::Mat shared(rows, cols, type, const_cast<void*>(array.data()), static_cast<std::size_t>(array.strides(0)));
    return array.ptr() == object.ptr() ? shared : shared.clone();
  }
  cv::Mat out(rows, cols, type);
  const auto* base = static_cast<const char*>(array.data());
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      for (int k = 0; k < channels; ++k) {
        const char* p = base + r * array.strides(0) + c * array.strides(1) + (channels > 1 ? k * array.strides(2) : 0);
        std::memcpy(out.ptr(r) + c * elem + k * channel_bytes, p, channel_bytes);
      }
    }
  }
  return out;
}

// --- Python values → config nodes ---------------------------------------------------------------

config::ConfigNode ToConfigNode(const py::handle& value, const std::string& path) {
  const util::SourceMark mark{"<python>", 0, 0};
  if (value.is_none()) return config::ConfigNode::Null(mark);
  if (py::isinstance<py::bool_>(value)) return config::ConfigNode::Scalar(value.cast<bool>() ? "true" : "false", mark);
  if (py::isinstance<py::int_>(value)) return config::ConfigNode::Scalar(py::str(value).cast<std::string>(), mark);
  if (py::isinstance<py::float_>(value)) {
    const double v = value.cast<double>();
    if (!std::isfinite(v)) throw py::value_error(path + ": expected a finite number, got " + py::repr(value).cast<std::string>());
    return config::ConfigNode::Scalar(py::repr(value).cast<std::string>(), mark);
  }
  if (py::isinstance<py::str>(value)) return config::ConfigNode::Scalar(value.cast<std::string>(), mark, true);
  if (py::isinstance<py::dict>(value)) {
    config::ConfigNode map = config::ConfigNode::Map(mark);
    for (auto item : value.cast<py::dict>()) {
      const std::string key = py::str(item.first).cast<std::string>();
      map.Set(key, ToConfigNode(item.second, config::ChildPath(path, key)), mark);
    }
    return map;
  }
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    config::ConfigNode seq = config::ConfigNode::Sequence(mark);
    std::size_t i = 0;
    for (auto item : value) seq.Append(ToConfigNode(item, config::ItemPath(path, i++)));
    return seq;
  }
  // numpy scalars and other numbers.
  if (py::hasattr(value, "__float__") && py::hasattr(value, "dtype")) {
    const char kind = value.attr("dtype").attr("kind").cast<std::string>()[0];
    if (kind == 'b') return ToConfigNode(py::bool_(value.cast<bool>()), path);
    if (kind == 'i' || kind == 'u') return ToConfigNode(py::int_(py::reinterpret_borrow<py::object>(value)), path);
    if (kind == 'f') return ToConfigNode(py::float_(py::reinterpret_borrow<py::object>(value)), path);
  }
  throw py::type_error(path + ": expected bool, int, float, str, list or dict, got " +
                       py::str(py::type::of(value).attr("__name__")).cast<std::string>());
}

config::ConfigNode KwargsToNode(const py::kwargs& kwargs) {
  config::ConfigNode map = config::ConfigNode::Map({"<python>", 0, 0});
  for (auto item : kwargs) {
    const std::string key = py::str(item.first).cast<std::string>();
    map.Set(key, ToConfigNode(item.second, key), {"<python>", 0, 0});
  }
  return map;
}

py::object FromConfigNode(const config::ConfigNode& node) {
  switch (node.type()) {
    case config::ConfigNode::Type::kNull: return py::none();
    case config::ConfigNode::Type::kScalar: {
      if (!node.quoted()) {
        if (auto b = node.AsBool()) return py::bool_(*b);
        if (auto i = node.AsInt()) return py::int_(*i);
        if (auto f = node.AsFloat()) return py::float_(*f);
      }
      return py::str(node.scalar());
    }
    case config::ConfigNode::Type::kSequence: {
      py::list list;
      for (const auto& item : node.items()) list.append(FromConfigNode(item));
      return list;
    }
    case config::ConfigNode::Type::kMap: {
      py::dict dict;
      for (const auto& entry : node.entries()) dict[py::str(entry.key)] = FromConfigNode(entry.value);
      return dict;
    }
  }
  return py::none();
}

// --- The plugin registry -------------------------------------------------------------------------

Runtime& GetRuntime() {
  static Runtime* runtime = [] {
    auto* r = new Runtime();
    std::unique_lock lock(r->mutex);
    r->load_status = r->loader.LoadFolders(plugin::PluginSearchPath({}), r->registry);
    r->loaded = true;
    return r;
  }();
  return *runtime;
}

namespace {
struct PluginCache {
  std::mutex mutex;
  std::map<std::string, std::shared_ptr<const plugin::Plugin>> entries;
};
PluginCache& GetPluginCache() {
  static auto* cache = new PluginCache();
  return *cache;
}
}  // namespace

template <typename Interface>
std::shared_ptr<const Interface> GetPlugin(const std::string& key, const py::kwargs& params) {
  Runtime& runtime = GetRuntime();
  const std::string kind(Interface::kKind);
  if (key.rfind(kind + "/", 0) != 0) {
    throw py::value_error("key: expected a '" + kind + "/...' plugin key, got '" + key + "'");
  }
  // Fast path: the same key and keyword values as an earlier call (repr of the kwargs dict; none
  // without kwargs, the common case of a voter's defaults).
  const std::string call_key = params.empty() ? key + "|" : key + "|" + py::repr(params).cast<std::string>();
  PluginCache& cache = GetPluginCache();
  {
    std::lock_guard cache_lock(cache.mutex);
    auto it = cache.entries.find(call_key);
    if (it != cache.entries.end()) return std::static_pointer_cast<const Interface>(it->second);
  }
  config::ConfigNode written = KwargsToNode(params);
  std::shared_lock lock(runtime.mutex);
  const plugin::PluginInfo* info = runtime.registry.Find(key);
  if (info == nullptr) ThrowStatus(runtime.registry.UnknownKey(key));
  util::Diagnostics diagnostics;
  config::ConfigNode resolved = info->schema->Resolve(written, "", &runtime.registry, diagnostics);
  if (diagnostics.has_errors()) ThrowDiagnostics(diagnostics, "invalid params for '" + key + "':");
  const std::string cache_key = key + " " + config::EmitYamlInline(resolved);
  {
    std::lock_guard cache_lock(cache.mutex);
    auto it = cache.entries.find(cache_key);
    if (it != cache.entries.end()) return std::static_pointer_cast<const Interface>(it->second);
  }
  auto created = runtime.registry.Create<Interface>(key, resolved);
  if (!created.ok()) ThrowStatus(created.status());
  std::shared_ptr<const Interface> instance(std::move(created).value());
  std::lock_guard cache_lock(cache.mutex);
  if (cache.entries.size() > 256) cache.entries.clear();  // params sweeps: keep the cache bounded
  cache.entries.emplace(cache_key, instance);
  cache.entries.emplace(call_key, instance);
  return instance;
}

template std::shared_ptr<const pipeline::Voter> GetPlugin<pipeline::Voter>(const std::string&, const py::kwargs&);
template std::shared_ptr<const pipeline::PoseSolver> GetPlugin<pipeline::PoseSolver>(const std::string&,
                                                                                      const py::kwargs&);
template std::shared_ptr<const pipeline::PoseRefiner> GetPlugin<pipeline::PoseRefiner>(const std::string&,
                                                                                        const py::kwargs&);

}  // namespace posevote::python
