// The `posevote._posevote` extension module: plugins, vote/solve/refine (this file), the
// pipeline and objects (pipeline.cc), metrics, BOP data and synthetic scenes (data.cc).
#include <pybind11/stl.h>

#include <cstring>
#include <optional>

#include "common.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/pipeline/pipeline.h"

namespace posevote::python {

void BindPipeline(py::module_& m);
void BindData(py::module_& m);

VoteArrays VoteArrays::Check(const py::handle& points_object, const py::handle& offsets_object,
                             const py::handle& confidences_object, bool offsets_have_magnitude, int obj_id) {
  VoteArrays v{FloatArray(points_object, "points"), FloatArray(offsets_object, "offsets")};
  v.points.RequireShape({-1, 3}, "an (M, 3) array of points");
  v.m = v.points.shape(0);
  v.single = v.offsets.ndim() == 2;
  const bool offsets_ok = v.single ? v.offsets.shape(0) == v.m && v.offsets.shape(1) == 3
                                   : v.offsets.ndim() == 3 && v.offsets.shape(1) == v.m && v.offsets.shape(2) == 3;
  if (!offsets_ok) {
    v.offsets.ShapeError("an (F, M, 3) or (M, 3) array of offsets with M = " + std::to_string(v.m));
  }
  v.fields = v.single ? 1 : v.offsets.shape(0);
  if (v.fields == 0) v.offsets.ShapeError("at least one field (F ≥ 1)");
  if (!confidences_object.is_none()) {
    FloatArray& c = v.confidences.emplace(confidences_object, "confidences");
    v.flat = c.ndim() == 1 && v.fields == 1 && c.shape(0) == v.m;
    v.two = c.ndim() == 2 && c.shape(0) == v.fields && c.shape(1) == v.m;
    const bool three = c.ndim() == 3 && c.shape(0) == v.fields && c.shape(1) == v.m && c.shape(2) == 1;
    if (!v.flat && !v.two && !three) {
      c.ShapeError("confidences of shape (F, M), (F, M, 1) or (M,) for one field, with F = " +
                   std::to_string(v.fields) + ", M = " + std::to_string(v.m));
    }
  }
  v.offsets_have_magnitude = offsets_have_magnitude;
  v.obj_id = obj_id;
  return v;
}

bool VoteArrays::Viewable() const {
  if (m == 0 || !points.Float32Contiguous() || !offsets.is_float32()) return false;
  // Each field's rows packed (a size-1 axis may have any stride); the fields anywhere.
  const int rows_axis = single ? 0 : 1;
  if ((m > 1 && offsets.stride(rows_axis) != 3 * 4) || offsets.stride(rows_axis + 1) != 4) return false;
  if (!confidences) return true;
  const FloatArray& c = *confidences;
  return c.is_float32() && (m == 1 || c.stride(flat ? 0 : 1) == 4);
}

void VoteArrays::Fill(pipeline::VoteInput& in) const {
  in.obj_id = obj_id;
  in.offsets_have_magnitude = offsets_have_magnitude;
  const auto floats = [](const char* data, py::ssize_t n) {
    return std::span<const float>(reinterpret_cast<const float*>(data), static_cast<std::size_t>(n));
  };
  if (Viewable()) {
    in.view.points = floats(points.data(), 3 * m);
    in.view.offsets.resize(static_cast<std::size_t>(fields));
    for (py::ssize_t f = 0; f < fields; ++f) {
      in.view.offsets[f] = floats(offsets.data() + (single ? 0 : f * offsets.stride(0)), 3 * m);
    }
    in.view.weights.resize(confidences ? static_cast<std::size_t>(fields) : 0);
    for (py::ssize_t f = 0; confidences && f < fields; ++f) {
      in.view.weights[f] = floats(confidences->data() + (flat ? 0 : f * confidences->stride(0)), m);
    }
    return;
  }
  ReadPoints3f(points, in.points);
  in.offsets.resize(static_cast<std::size_t>(fields));
  for (py::ssize_t f = 0; f < fields; ++f) {
    if (single) {
      ReadPoints3f(offsets, in.offsets[f]);
    } else {
      ReadFieldPoints3f(offsets, f, in.offsets[f]);
    }
  }
  in.weights.resize(confidences ? static_cast<std::size_t>(fields) : 0);
  if (!confidences) return;
  const FloatArray& c = *confidences;
  for (py::ssize_t f = 0; f < fields; ++f) {
    Eigen::VectorXf& w = in.weights[f];
    w.resize(m);
    if (flat) {
      if (c.Float32Contiguous() && m > 0) {
        std::memcpy(w.data(), c.data(), sizeof(float) * m);
      } else {
        for (py::ssize_t i = 0; i < m; ++i) w[i] = static_cast<float>(c.Get(i));
      }
    } else if (c.is_float32() && c.stride(1) == 4 && m > 0) {
      std::memcpy(w.data(), c.data() + f * c.stride(0), sizeof(float) * m);
    } else {
      for (py::ssize_t i = 0; i < m; ++i) w[i] = static_cast<float>(two ? c.Get(f, i) : c.Get(f, i, 0));
    }
  }
}

namespace {

std::vector<std::string> StatusStrings(const std::vector<util::Status>& statuses) {
  std::vector<std::string> out;
  for (const util::Status& s : statuses) out.push_back(s.ok() ? "ok" : s.ToString());
  return out;
}

// A Keypoints made from an (F, 3) array and an optional per-field boolean mask.
pipeline::Keypoints ReadKeypoints(const py::handle& keypoints_object, const py::handle& field_ok) {
  FloatArray a(keypoints_object, "keypoints");
  a.RequireShape({-1, 3}, "an (F, 3) array of keypoints");
  a.RequireFinite();
  pipeline::Keypoints k;
  k.positions = ToPoints3d(a);
  k.field_status.assign(k.positions.rows(), util::Status::Ok());
  if (!field_ok.is_none()) {
    py::array mask = py::module_::import("numpy").attr("asarray")(field_ok, "bool");
    if (mask.ndim() != 1 || mask.shape(0) != k.positions.rows()) {
      throw py::value_error("field_ok: expected a boolean array of shape (" + std::to_string(k.positions.rows()) + ",)");
    }
    auto r = mask.unchecked<bool, 1>();
    for (py::ssize_t f = 0; f < mask.shape(0); ++f) {
      if (!r(f)) k.field_status[f] = util::Degenerate("left out by field_ok");
    }
  }
  return k;
}

py::tuple PoseTuple(const geometry::Rigid3d& pose) {
  return py::make_tuple(ToNumpy(pose.rotation), ToNumpy(pose.translation));
}

}  // namespace

void BindKeypoints(py::module_& m) {
  py::class_<KeypointsResult>(m, "Keypoints", "What a voter returns: one camera-frame position per field.")
      .def_property_readonly(
          "positions", [](const KeypointsResult& k) { return ToNumpy(k.keypoints.positions); },
          "(F, 3) float64, metres, camera frame")
      .def_property_readonly(
          "covariances",
          [](const KeypointsResult& k) -> py::object {
            if (k.keypoints.covariances.empty()) return py::none();
            py::array_t<double> out({static_cast<py::ssize_t>(k.keypoints.covariances.size()), py::ssize_t{3}, py::ssize_t{3}});
            auto r = out.mutable_unchecked<3>();
            for (std::size_t f = 0; f < k.keypoints.covariances.size(); ++f)
              for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) r(f, i, j) = k.keypoints.covariances[f](i, j);
            return std::move(out);
          },
          "(F, 3, 3) float64 (m²), or None when the voter gives none")
      .def_property_readonly(
          "spread_m", [](const KeypointsResult& k) { return py::array_t<double>(py::cast(k.keypoints.spread_m)); },
          "(F,) weighted RMS residual of the votes (m)")
      .def_property_readonly(
          "inlier_counts",
          [](const KeypointsResult& k) { return py::array_t<int>(py::cast(k.keypoints.inlier_counts)); },
          "(F,) votes that supported each position")
      .def_property_readonly(
          "condition", [](const KeypointsResult& k) { return py::array_t<double>(py::cast(k.keypoints.condition)); },
          "(F,) condition numbers (empty when the voter has none)")
      .def_property_readonly(
          "field_status", [](const KeypointsResult& k) { return StatusStrings(k.keypoints.field_status); },
          "per field 'ok' or 'code: message'")
      .def_property_readonly(
          "field_ok",
          [](const KeypointsResult& k) {
            std::vector<bool> ok;
            for (const auto& s : k.keypoints.field_status) ok.push_back(s.ok());
            return py::array_t<bool>(py::cast(ok));
          },
          "(F,) bool: the field voted cleanly")
      .def("__len__", [](const KeypointsResult& k) { return k.keypoints.positions.rows(); })
      .def("__repr__", [](const KeypointsResult& k) {
        return "<posevote.Keypoints F=" + std::to_string(k.keypoints.positions.rows()) + ">";
      });
}

PYBIND11_MODULE(_posevote, m) {
  m.doc() = "posevote: keypoint-voting 6D object pose estimation (C++ core, Python binding).";
  RegisterExceptions(m);
  BindKeypoints(m);

  m.def(
      "plugins",
      [](const std::string& kind) {
        Runtime& runtime = GetRuntime();
        std::shared_lock lock(runtime.mutex);
        py::list out;
        for (const plugin::PluginInfo* info : runtime.registry.List(kind)) {
          py::list params;
          for (const config::ParamSpec& spec : info->schema->specs()) {
            py::dict p;
            p["name"] = spec.name;
            p["type"] = std::string(config::ParamTypeName(spec.type));
            p["default"] = FromConfigNode(spec.default_value);
            p["required"] = spec.required;
            p["min"] = spec.min ? py::object(py::float_(*spec.min)) : py::object(py::none());
            p["max"] = spec.max ? py::object(py::float_(*spec.max)) : py::object(py::none());
            p["unit"] = spec.unit;
            p["help"] = spec.help;
            p["choices"] = spec.choices;
            params.append(p);
          }
          py::dict d;
          d["key"] = info->key;
          d["kind"] = info->kind();
          d["name"] = info->name();
          d["description"] = info->description;
          d["library"] = info->library;
          d["params"] = params;
          out.append(d);
        }
        return out;
      },
      py::arg("kind") = "",
      "Every plugin found on the search path (POSEVOTE_PLUGIN_PATH, the build tree, the install prefix):\n"
      "a list of dicts with key, kind, name, description, library and params (name, type, default,\n"
      "required, min, max, unit, help, choices). `kind` filters ('voter', 'solver', ...).");

  m.def(
      "plugin_load_errors",
      [] {
        Runtime& runtime = GetRuntime();
        std::shared_lock lock(runtime.mutex);
        return runtime.load_status.ok() ? std::string() : runtime.load_status.ToString();
      },
      "Libraries on the search path that failed to load ('' when none did).");

  m.def(
      "vote",
      [](const std::string& key, const py::handle& points, const py::handle& offsets, const py::handle& confidences,
         bool offsets_have_magnitude, const py::kwargs& params) {
        std::shared_ptr<const pipeline::Voter> voter = GetPlugin<pipeline::Voter>(key, params);
        // Shapes and dtypes are checked with the GIL (messages, sequence conversion); the view or
        // copy into the VoteInput and the vote run in one stretch without it; `arrays` keeps the
        // viewed arrays alive until the vote has returned.
        const VoteArrays arrays = VoteArrays::Check(points, offsets, confidences, offsets_have_magnitude, 0);
        pipeline::VoteInput input;
        util::Result<pipeline::Keypoints> result = util::Internal("not run");
        {
          py::gil_scoped_release release;
          arrays.Fill(input);
          result = voter->Vote(input);
        }
        return KeypointsResult{ValueOrThrow(std::move(result))};
      },
      py::arg("key"), py::arg("points"), py::arg("offsets"), py::arg("confidences") = py::none(), py::kw_only(),
      py::arg("offsets_have_magnitude") = true,
      "Votes one object's fields with the voter plugin `key` ('voter/wvwv', 'voter/meanshift', ...).\n\n"
      "points: (M, 3) camera-frame points (m); offsets: (F, M, 3) offsets point − keypoint (m), or\n"
      "(M, 3) for one field; confidences: (F, M), (F, M, 1) or (M,) in [0, 1], or None (all 1).\n"
      "float32 or float64, any memory order. **params are the plugin's params (posevote.plugins()),\n"
      "e.g. top_k=80 or bandwidth_m=0.04, validated by its schema (ConfigError on a bad one).\n"
      "Votes with NaN/inf or zero weight are skipped, as the voters document; a call with no usable\n"
      "vote raises DegenerateError. Returns Keypoints. Releases the GIL while voting.");

  m.def(
      "solve",
      [](const std::string& key, const py::handle& model_points, const py::handle& keypoints,
         const py::handle& field_ok, const py::kwargs& params) {
        std::shared_ptr<const pipeline::PoseSolver> solver = GetPlugin<pipeline::PoseSolver>(key, params);
        FloatArray model(model_points, "model_points");
        model.RequireShape({-1, 3}, "an (F, 3) array of model points");
        model.RequireFinite();
        const Points3d model_d = ToPoints3d(model);
        pipeline::Keypoints k = ReadKeypoints(keypoints, field_ok);
        if (k.positions.rows() != model_d.rows()) {
          throw py::value_error("keypoints: expected " + std::to_string(model_d.rows()) +
                                " rows, one per model point, got " + std::to_string(k.positions.rows()));
        }
        util::Result<geometry::Rigid3d> pose = util::Internal("not run");
        {
          py::gil_scoped_release release;
          pose = solver->Solve(model_d, k);
        }
        return PoseTuple(ValueOrThrow(std::move(pose)));
      },
      py::arg("key"), py::arg("model_points"), py::arg("keypoints"), py::arg("field_ok") = py::none(),
      "Fits cam_from_obj with the solver plugin `key` ('solver/kabsch'): model_points (F, 3) in the\n"
      "object frame, keypoints (F, 3) in the camera frame, row by row; field_ok (F,) bool leaves\n"
      "fields out. Returns (R (3, 3), t (3,)), float64, metres.");

  m.def(
      "refine",
      [](const std::string& key, const py::handle& rotation, const py::handle& translation,
         const py::handle& model_points, const py::handle& keypoints, const py::handle& points,
         const py::handle& offsets, const py::handle& confidences, const py::handle& model_vertices,
         const py::handle& model_normals, const py::kwargs& params) {
        std::shared_ptr<const pipeline::PoseRefiner> refiner = GetPlugin<pipeline::PoseRefiner>(key, params);
        const geometry::Rigid3d initial = ToRigid(rotation, translation, "R, t");
        FloatArray model(model_points, "model_points");
        model.RequireShape({-1, 3}, "an (F, 3) array of model points");
        model.RequireFinite();
        const Points3d model_d = ToPoints3d(model);
        pipeline::Keypoints k = ReadKeypoints(keypoints, py::none());
        if (k.positions.rows() != model_d.rows()) {
          throw py::value_error("keypoints: expected " + std::to_string(model_d.rows()) + " rows, got " +
                                std::to_string(k.positions.rows()));
        }
        pipeline::VoteInput votes;
        std::optional<VoteArrays> arrays;  // what `votes` may view, alive through Refine
        if (!points.is_none()) {
          if (offsets.is_none()) {
            FloatArray p(points, "points");
            votes.points = ToPoints3f(p);
          } else {
            arrays.emplace(VoteArrays::Check(points, offsets, confidences, true, 0));
          }
        }
        pipeline::ObjectModel object;
        if (!model_vertices.is_none()) {
          FloatArray v(model_vertices, "model_vertices");
          object.vertices = ToPoints3f(v);
        }
        if (!model_normals.is_none()) {
          FloatArray n(model_normals, "model_normals");
          object.normals = ToPoints3f(n);
          if (object.normals.rows() != object.vertices.rows()) {
            throw py::value_error("model_normals: expected one normal per model vertex (" +
                                  std::to_string(object.vertices.rows()) + ")");
          }
        }
        object.keypoints = model_d;
        pipeline::RefineInput in;
        in.cam_from_obj = initial;
        in.model_points = &model_d;
        in.keypoints = &k;
        in.votes = &votes;
        in.model = &object;
        util::Result<pipeline::RefineResult> refined = util::Internal("not run");
        {
          py::gil_scoped_release release;
          if (arrays) arrays->Fill(votes);
          refined = refiner->Refine(in);
        }
        pipeline::RefineResult r = ValueOrThrow(std::move(refined));
        py::dict out;
        out["R"] = ToNumpy(r.cam_from_obj.rotation);
        out["t"] = ToNumpy(r.cam_from_obj.translation);
        out["report"] = r.report;
        out["iterations"] = r.iterations;
        return out;
      },
      py::arg("key"), py::arg("R"), py::arg("t"), py::arg("model_points"), py::arg("keypoints"), py::kw_only(),
      py::arg("points") = py::none(), py::arg("offsets") = py::none(), py::arg("confidences") = py::none(),
      py::arg("model_vertices") = py::none(), py::arg("model_normals") = py::none(),
      "Refines an initial pose (R, t) with the refiner plugin `key` ('refiner/ceres', 'refiner/icp').\n"
      "model_points/keypoints: the fields (F, 3), object and camera frame; points (M, 3) the object's\n"
      "observed points (with offsets/confidences, its votes); model_vertices/model_normals (V, 3) the\n"
      "model surface for point-to-plane / ICP. Returns {'R', 't', 'report', 'iterations'}.");

  BindPipeline(m);
  BindData(m);
}

}  // namespace posevote::python
