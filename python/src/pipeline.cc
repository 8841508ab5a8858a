// posevote.Pipeline, posevote.Pose, posevote.ObjectModel / ObjectSet.
#include <pybind11/stl.h>

#include <filesystem>

#include "common.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/dataset.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/util/timer.h"

namespace posevote::python {

namespace {

using ObjectSetPtr = std::shared_ptr<const pipeline::ObjectSet>;

struct PyObjectSet {
  ObjectSetPtr objects;
};

struct PyFrameResult {
  pipeline::FrameResult result;
  Points3f points;
  Eigen::VectorXi pixel_index;
  int width = 0, height = 0;
};

std::vector<std::string> StatusStrings(const std::vector<util::Status>& statuses) {
  std::vector<std::string> out;
  for (const util::Status& s : statuses) out.push_back(s.ok() ? "ok" : s.ToString());
  return out;
}

py::dict Timings(const pipeline::StageTimings& timings) {
  py::dict d;
  for (const auto& [stage, ms] : timings.stages_ms) d[py::str(stage)] = ms;
  return d;
}

pipeline::ObjectModel MakeObjectModel(int obj_id, const py::handle& vertices, const py::handle& keypoints,
                                      const py::handle& center, double diameter, const py::handle& radius,
                                      bool symmetric, const py::handle& normals, const py::handle& faces,
                                      const std::string& name) {
  if (obj_id < 1) throw py::value_error("obj_id: expected a BOP object id ≥ 1, got " + std::to_string(obj_id));
  pipeline::ObjectModel model;
  model.obj_id = obj_id;
  model.name = name.empty() ? "obj_" + std::to_string(obj_id) : name;
  FloatArray v(vertices, "vertices");
  v.RequireShape({-1, 3}, "a (V, 3) array of model points");
  if (v.shape(0) == 0) v.ShapeError("at least one vertex");
  v.RequireFinite();
  model.vertices = ToPoints3f(v);
  FloatArray k(keypoints, "keypoints");
  k.RequireShape({-1, 3}, "a (K, 3) array of keypoints");
  k.RequireFinite();
  model.keypoints = ToPoints3d(k);
  if (!center.is_none()) model.center = ToVector3d(center, "center");
  if (!normals.is_none()) {
    FloatArray n(normals, "normals");
    n.RequireShape({v.shape(0), 3}, "a (V, 3) array of vertex normals");
    model.normals = ToPoints3f(n);
  }
  if (!faces.is_none()) {
    py::array_t<int, py::array::c_style | py::array::forcecast> f = py::array_t<int, py::array::c_style | py::array::forcecast>::ensure(faces);
    if (!f || f.ndim() != 2 || f.shape(1) != 3) throw py::value_error("faces: expected an (F, 3) integer array");
    model.faces.resize(f.shape(0), 3);
    auto r = f.unchecked<2>();
    for (py::ssize_t i = 0; i < f.shape(0); ++i)
      for (int j = 0; j < 3; ++j) {
        if (r(i, j) < 0 || r(i, j) >= v.shape(0)) throw py::value_error("faces: vertex index out of range");
        model.faces(i, j) = r(i, j);
      }
  }
  double max_radius = 0, max_diameter = 0;
  for (Eigen::Index i = 0; i < model.vertices.rows(); ++i) {
    max_radius = std::max(max_radius, (model.vertices.row(i).cast<double>().transpose() - model.center).norm());
  }
  if (diameter <= 0) {
    // Largest vertex-to-vertex distance, O(V²): only when not given.
    for (Eigen::Index i = 0; i < model.vertices.rows(); ++i)
      for (Eigen::Index j = i + 1; j < model.vertices.rows(); ++j)
        max_diameter = std::max(max_diameter, static_cast<double>((model.vertices.row(i) - model.vertices.row(j)).norm()));
    diameter = max_diameter;
  }
  model.diameter = diameter;
  model.radius = radius.is_none() ? max_radius : radius.cast<double>();
  model.symmetric = symmetric;
  return model;
}

const pipeline::ObjectModel& FindObject(const PyObjectSet& set, int obj_id) {
  auto it = set.objects->find(obj_id);
  if (it == set.objects->end()) {
    std::string known;
    for (const auto& [id, model] : *set.objects) known += (known.empty() ? "" : ", ") + std::to_string(id);
    throw py::key_error("obj_id " + std::to_string(obj_id) + " is not in the object set (ids: " + known + ")");
  }
  return it->second;
}

// A Frame over numpy images (shared buffers where the layout allows; `keep` holds the arrays).
pipeline::Frame MakeFrame(const py::handle& rgb, const py::handle& depth, const py::handle& k,
                          const py::object& depth_scale, const py::handle& label_map, const py::handle& ground_truth,
                          const std::string& frame_id) {
  pipeline::Frame frame;
  py::array depth_array = py::module_::import("numpy").attr("asarray")(depth);
  const char kind = depth_array.dtype().kind();
  if (depth_array.ndim() != 2) throw py::value_error("depth: expected an (H, W) image");
  if (kind == 'u' || kind == 'i') {
    const double scale_mm = depth_scale.is_none() ? 1.0 : depth_scale.cast<double>();
    if (!(scale_mm > 0)) throw py::value_error("depth_scale: expected a positive number of mm per depth unit");
    cv::Mat raw = ToMat(depth_array, CV_32FC1, "depth");
    frame.depth = raw * (scale_mm / 1000.0);
  } else if (kind == 'f') {
    cv::Mat d = ToMat(depth_array, CV_32FC1, "depth");
    if (!depth_scale.is_none()) {
      const double scale_mm = depth_scale.cast<double>();
      if (!(scale_mm > 0)) throw py::value_error("depth_scale: expected a positive number of mm per depth unit");
      frame.depth = d * (scale_mm / 1000.0);
    } else {
      frame.depth = d.clone();  // metres as given; a clone so the frame does not alias the caller's array
    }
  } else {
    throw py::type_error("depth: expected an integer (with depth_scale) or float (metres) image");
  }
  const int height = frame.depth.rows, width = frame.depth.cols;
  if (!rgb.is_none()) {
    frame.rgb = ToMat(rgb, CV_8UC3, "rgb").clone();
    if (frame.rgb.rows != height || frame.rgb.cols != width) {
      throw py::value_error("rgb: expected the size of depth (" + std::to_string(height) + ", " + std::to_string(width) + ")");
    }
  }
  frame.camera = ToCamera(k, width, height, "K");
  if (!label_map.is_none()) {
    frame.label_map = ToMat(label_map, CV_32SC1, "label_map").clone();
    if (frame.label_map.rows != height || frame.label_map.cols != width) {
      throw py::value_error("label_map: expected the size of depth");
    }
  }
  if (!ground_truth.is_none()) {
    std::size_t i = 0;
    for (auto item : ground_truth) {
      const std::string name = "ground_truth[" + std::to_string(i++) + "]";
      py::sequence entry = py::reinterpret_borrow<py::sequence>(item);
      if (entry.size() != 3) throw py::value_error(name + ": expected (obj_id, R, t)");
      pipeline::ObjectGroundTruth gt;
      gt.obj_id = entry[0].cast<int>();
      gt.cam_from_obj = ToRigid(entry[1], entry[2], name);
      frame.ground_truth.push_back(gt);
    }
  }
  frame.frame_id = frame_id;
  return frame;
}

std::unique_ptr<pipeline::Pipeline> ComposeLoaded(std::optional<pipeline::LoadedConfig> loaded,
                                                  util::Diagnostics& diagnostics, const std::string& what,
                                                  Runtime& runtime) {
  if (!loaded) ThrowDiagnostics(diagnostics, what);
  auto composed = pipeline::Pipeline::Compose(loaded->options, runtime.registry, diagnostics);
  if (composed == nullptr) ThrowDiagnostics(diagnostics, what);
  return composed;
}

struct PyPipeline {
  std::shared_ptr<const pipeline::Pipeline> pipeline;
  std::string resolved_yaml;
};

}  // namespace

ObjectSetPtr ObjectsOf(const py::handle& objects);

void BindPipeline(py::module_& m) {
  py::class_<pipeline::ObjectModel>(m, "ObjectModel",
                                    "One object's model: points, keypoints and center in the object frame (m).")
      .def(py::init(&MakeObjectModel), py::arg("obj_id"), py::arg("vertices"), py::arg("keypoints"),
           py::arg("center") = py::none(), py::arg("diameter") = 0.0, py::arg("radius") = py::none(),
           py::arg("symmetric") = false, py::arg("normals") = py::none(), py::arg("faces") = py::none(),
           py::arg("name") = "",
           "vertices (V, 3) model points, keypoints (K, 3) without the center, center (3,) (default 0),\n"
           "diameter (m; computed from the vertices when ≤ 0), radius (default: largest distance from\n"
           "the center to a vertex), symmetric (scored with ADD-S).")
      .def_readonly("obj_id", &pipeline::ObjectModel::obj_id)
      .def_readonly("name", &pipeline::ObjectModel::name)
      .def_readonly("diameter", &pipeline::ObjectModel::diameter)
      .def_readonly("radius", &pipeline::ObjectModel::radius)
      .def_readonly("symmetric", &pipeline::ObjectModel::symmetric)
      .def_property_readonly("vertices", [](const pipeline::ObjectModel& o) { return ToNumpy(o.vertices); })
      .def_property_readonly("normals", [](const pipeline::ObjectModel& o) { return ToNumpy(o.normals); })
      .def_property_readonly("faces",
                             [](const pipeline::ObjectModel& o) {
                               py::array_t<int> f({o.faces.rows(), Eigen::Index{3}});
                               auto r = f.mutable_unchecked<2>();
                               for (Eigen::Index i = 0; i < o.faces.rows(); ++i)
                                 for (int j = 0; j < 3; ++j) r(i, j) = o.faces(i, j);
                               return f;
                             })
      .def_property_readonly("keypoints", [](const pipeline::ObjectModel& o) { return ToNumpy(o.keypoints); })
      .def_property_readonly("center", [](const pipeline::ObjectModel& o) { return ToNumpy(o.center); })
      .def(
          "field_points", [](const pipeline::ObjectModel& o, bool with_center) { return ToNumpy(o.FieldPoints(with_center)); },
          py::arg("with_center") = true, "The fields a pipeline fits to: the keypoints, then the center (F, 3).")
      .def("__repr__", [](const pipeline::ObjectModel& o) {
        return "<posevote.ObjectModel " + std::to_string(o.obj_id) + " '" + o.name + "' V=" +
               std::to_string(o.vertices.rows()) + " K=" + std::to_string(o.keypoints.rows()) + ">";
      });

  py::class_<PyObjectSet>(m, "ObjectSet", "The objects a pipeline may find, by BOP id (immutable).")
      .def(py::init([](const std::vector<pipeline::ObjectModel>& models) {
             auto set = std::make_shared<pipeline::ObjectSet>();
             for (const auto& model : models) {
               if (!set->emplace(model.obj_id, model).second) {
                 throw py::value_error("models: obj_id " + std::to_string(model.obj_id) + " appears twice");
               }
             }
             return PyObjectSet{set};
           }),
           py::arg("models"), "From a list of ObjectModel.")
      .def_static(
          "load",
          [](const std::string& models_dir, int num_keypoints) {
            util::Result<pipeline::ObjectSet> loaded = util::Internal("not run");
            {
              py::gil_scoped_release release;
              loaded = pipeline::LoadObjectModels(models_dir, num_keypoints);
            }
            return PyObjectSet{std::make_shared<pipeline::ObjectSet>(ValueOrThrow(std::move(loaded)))};
          },
          py::arg("models_dir"), py::arg("num_keypoints") = 8,
          "A BOP models folder: models_info.json, obj_NNNNNN.ply (mm → m) and obj_NNNNNN_keypoints.json\n"
          "when present (else FPS keypoints).")
      .def_static(
          "synthetic",
          [](int num_objects, int num_keypoints) {
            synth::SyntheticObjectsOptions options;
            options.num_keypoints = num_keypoints;
            util::Result<pipeline::ObjectSet> made = util::Internal("not run");
            {
              py::gil_scoped_release release;
              made = synth::MakeSyntheticObjects(num_objects, options);
            }
            return PyObjectSet{std::make_shared<pipeline::ObjectSet>(ValueOrThrow(std::move(made)))};
          },
          py::arg("num_objects"), py::arg("num_keypoints") = 8,
          "The procedural objects of posevote's synthetic scenes (ids 1..num_objects).")
      .def("__len__", [](const PyObjectSet& s) { return s.objects->size(); })
      .def("__contains__", [](const PyObjectSet& s, int id) { return s.objects->count(id) > 0; })
      .def("__getitem__", [](const PyObjectSet& s, int id) { return FindObject(s, id); })
      .def("ids",
           [](const PyObjectSet& s) {
             std::vector<int> ids;
             for (const auto& [id, model] : *s.objects) ids.push_back(id);
             return ids;
           })
      .def("__iter__", [](const PyObjectSet& s) {
        std::vector<int> ids;
        for (const auto& [id, model] : *s.objects) ids.push_back(id);
        return py::iter(py::cast(ids));
      });

  py::class_<pipeline::PoseEstimate>(m, "Pose", "The pose of one object: cam_from_obj = (R, t), x_cam = R·x_obj + t.")
      .def_readonly("obj_id", &pipeline::PoseEstimate::obj_id)
      .def_readonly("score", &pipeline::PoseEstimate::score, "fraction of fields that voted cleanly, in [0, 1]")
      .def_property_readonly("R", [](const pipeline::PoseEstimate& p) { return ToNumpy(p.cam_from_obj.rotation); },
                             "(3, 3) float64")
      .def_property_readonly("t", [](const pipeline::PoseEstimate& p) { return ToNumpy(p.cam_from_obj.translation); },
                             "(3,) float64, metres")
      .def_property_readonly("matrix", [](const pipeline::PoseEstimate& p) { return PoseMatrix(p.cam_from_obj); },
                             "(4, 4) float64")
      .def_property_readonly("keypoints",
                             [](const pipeline::PoseEstimate& p) { return KeypointsResult{p.keypoints}; },
                             "the voted fields the pose was fit to (Keypoints)")
      .def_property_readonly("field_status",
                             [](const pipeline::PoseEstimate& p) { return StatusStrings(p.keypoints.field_status); },
                             "per field 'ok' or 'code: message'")
      .def_property_readonly("ok", [](const pipeline::PoseEstimate& p) { return p.status.ok(); },
                             "False: no pose should be used (see status)")
      .def_property_readonly("status",
                             [](const pipeline::PoseEstimate& p) { return p.status.ok() ? std::string("ok") : p.status.ToString(); })
      .def_property_readonly("timings", [](const pipeline::PoseEstimate& p) { return Timings(p.timings); },
                             "{stage: ms} for vote, solve, refine")
      .def("__repr__", [](const pipeline::PoseEstimate& p) {
        return "<posevote.Pose obj_id=" + std::to_string(p.obj_id) + " score=" + std::to_string(p.score) +
               (p.status.ok() ? "" : " status=" + p.status.ToString()) + ">";
      });

  py::class_<PyFrameResult>(m, "FrameResult", "One frame through a pipeline: poses, the fields and the stage times.")
      .def_property_readonly("poses", [](const PyFrameResult& r) { return r.result.poses; })
      .def_property_readonly("timings", [](const PyFrameResult& r) { return Timings(r.result.timings); })
      .def_property_readonly(
          "fields",
          [](const PyFrameResult& r) {
            const pipeline::FieldPrediction& p = r.result.prediction;
            const py::ssize_t n = p.num_points(), f = p.num_fields();
            py::dict d;
            d["points"] = ToNumpy(r.points);
            d["pixel_index"] = py::array_t<int>(r.pixel_index.size(), r.pixel_index.data());
            d["labels"] = py::array_t<int>(n, p.labels.data());
            if (!p.label_scores.empty()) d["label_scores"] = py::array_t<float>(n, p.label_scores.data());
            py::array_t<float> offsets({f, n, py::ssize_t{3}});
            for (py::ssize_t k = 0; k < f; ++k) {
              if (n > 0) std::memcpy(offsets.mutable_data(k), p.offsets[k].data(), sizeof(float) * n * 3);
            }
            d["offsets"] = offsets;
            if (!p.confidences.empty()) {
              py::array_t<float> c({f, n});
              for (py::ssize_t k = 0; k < f; ++k) {
                if (n > 0) std::memcpy(c.mutable_data(k), p.confidences[k].data(), sizeof(float) * n);
              }
              d["confidences"] = c;
            }
            d["num_keypoints"] = p.num_keypoints;
            d["has_center"] = p.has_center;
            d["offsets_have_magnitude"] = p.offsets_have_magnitude;
            d["width"] = r.width;
            d["height"] = r.height;
            return d;
          },
          "The predictor's output after the mask filter, with the sampled points: points (N, 3), pixel_index\n"
          "(N,) row·width + column ((0,) for predictor/replay's own points), labels (N,), label_scores (N,), offsets (F, N, 3) (field K is the center\n"
          "when has_center), confidences (F, N), num_keypoints, has_center, offsets_have_magnitude.");

  py::class_<PyPipeline>(m, "Pipeline",
                         "A composed pipeline (preprocess → predictor → mask filter → voter → solver → refiner).\n"
                         "Immutable; run/estimate may be called from several threads at once.")
      .def_static(
          "from_yaml",
          [](const std::string& path, const std::vector<std::string>& overrides) {
            Runtime& runtime = GetRuntime();
            util::Diagnostics diagnostics;
            std::unique_lock lock(runtime.mutex);  // the config may load more plugin libraries
            auto loaded = pipeline::LoadPipelineConfig(path, overrides, runtime.loader, runtime.registry, diagnostics);
            std::string yaml = loaded ? config::EmitYaml(loaded->resolved) : "";
            auto composed = ComposeLoaded(std::move(loaded), diagnostics, "cannot compose the pipeline of " + path + ":",
                                          runtime);
            return PyPipeline{std::move(composed), yaml};
          },
          py::arg("path"), py::arg("overrides") = std::vector<std::string>{},
          "Loads a pipeline config (docs/config.md). overrides: ['voter.type=voter/meanshift', ...] as\n"
          "`--set`. Raises ConfigError listing every problem (FILE:LINE:COL: error: path: message).")
      .def_static(
          "from_string",
          [](const std::string& text, const std::vector<std::string>& overrides, const std::string& base_dir) {
            Runtime& runtime = GetRuntime();
            util::Diagnostics diagnostics;
            auto tree = config::ParseYamlString(text, "<string>", diagnostics);
            if (!tree) ThrowDiagnostics(diagnostics, "cannot parse the pipeline config:");
            std::unique_lock lock(runtime.mutex);
            auto loaded = pipeline::LoadPipelineConfigTree(std::move(*tree), base_dir, overrides, runtime.loader,
                                                           runtime.registry, diagnostics);
            std::string yaml = loaded ? config::EmitYaml(loaded->resolved) : "";
            auto composed = ComposeLoaded(std::move(loaded), diagnostics, "cannot compose the pipeline:", runtime);
            return PyPipeline{std::move(composed), yaml};
          },
          py::arg("text"), py::arg("overrides") = std::vector<std::string>{}, py::arg("base_dir") = ".",
          "The same for YAML text; relative paths in it are relative to base_dir.")
      .def_property_readonly("config", [](const PyPipeline& p) { return p.resolved_yaml; },
                             "the resolved config as YAML, every default filled in")
      .def_property_readonly("predictor", [](const PyPipeline& p) { return p.pipeline->predictor().key(); })
      .def_property_readonly("voter", [](const PyPipeline& p) { return p.pipeline->voter().key(); })
      .def_property_readonly("solver", [](const PyPipeline& p) { return p.pipeline->solver().key(); })
      .def_property_readonly("refiner", [](const PyPipeline& p) -> py::object {
        return p.pipeline->refiner() ? py::object(py::str(p.pipeline->refiner()->key())) : py::object(py::none());
      })
      .def(
          "run_frame",
          [](const PyPipeline& p, const py::handle& rgb, const py::handle& depth, const py::handle& k,
             const py::handle& objects, const py::object& depth_scale, const py::handle& label_map,
             const py::handle& ground_truth, const std::string& frame_id) {
            ObjectSetPtr set = ObjectsOf(objects);
            pipeline::Frame frame = MakeFrame(rgb, depth, k, depth_scale, label_map, ground_truth, frame_id);
            PyFrameResult out;
            util::Status failure;
            {
              py::gil_scoped_release release;
              util::Stopwatch watch;
              auto observation = p.pipeline->Preprocess(frame);
              const double preprocess_ms = watch.ElapsedMs();
              if (!observation.ok()) {
                failure = observation.status();
              } else {
                auto result = p.pipeline->RunObservation(frame, observation.value(), *set);
                if (!result.ok()) {
                  failure = result.status();
                } else {
                  out.result = std::move(result).value();
                  out.result.timings.stages_ms.insert(out.result.timings.stages_ms.begin(), {"preprocess", preprocess_ms});
                  out.points = out.result.prediction.PointsOr(observation.value().points);
                  // Replayed fields have their own points, of no pixel of this frame.
                  if (!out.result.prediction.has_points()) out.pixel_index = std::move(observation.value().pixel_index);
                  out.width = frame.depth.cols;
                  out.height = frame.depth.rows;
                }
              }
            }
            OkOrThrow(failure);
            return out;
          },
          py::arg("rgb"), py::arg("depth"), py::arg("K"), py::arg("objects"), py::kw_only(),
          py::arg("depth_scale") = py::none(), py::arg("label_map") = py::none(), py::arg("ground_truth") = py::none(),
          py::arg("frame_id") = "python",
          "run(), returning the FrameResult (poses, fields with the sampled points, stage times).")
      .def(
          "estimate",
          [](const PyPipeline& p, const py::handle& points, const py::handle& offsets, const py::handle& confidences,
             int obj_id, const py::handle& objects, bool offsets_have_magnitude) {
            ObjectSetPtr set = ObjectsOf(objects);
            const pipeline::ObjectModel& model = FindObject(PyObjectSet{set}, obj_id);
            const VoteArrays arrays = VoteArrays::Check(points, offsets, confidences, offsets_have_magnitude, obj_id);
            const int k = static_cast<int>(model.keypoints.rows());
            const int f = static_cast<int>(arrays.fields);
            if (f != k && f != k + 1) {
              throw py::value_error("offsets: expected " + std::to_string(k) + " or " + std::to_string(k + 1) +
                                    " fields (object " + std::to_string(obj_id) + " has " + std::to_string(k) +
                                    " keypoints, + the center), got " + std::to_string(f));
            }
            pipeline::VoteInput votes;  // views `arrays` where it can
            py::gil_scoped_release release;
            arrays.Fill(votes);
            return p.pipeline->EstimatePose(votes, model, f == k + 1);
          },
          py::arg("points"), py::arg("offsets"), py::arg("confidences"), py::arg("obj_id"), py::arg("objects"),
          py::kw_only(), py::arg("offsets_have_magnitude") = true,
          "Vote → solve → refine for one object's fields (points (M, 3), offsets (F, M, 3) with F = K or\n"
          "K + 1 (the center last), confidences (F, M) or None). Returns a Pose; a failure is in\n"
          "Pose.ok / Pose.status, as the pipeline reports it.");
}

ObjectSetPtr ObjectsOf(const py::handle& objects) {
  if (py::isinstance<PyObjectSet>(objects)) return objects.cast<const PyObjectSet&>().objects;
  if (py::isinstance<py::list>(objects) || py::isinstance<py::tuple>(objects)) {
    auto set = std::make_shared<pipeline::ObjectSet>();
    for (auto item : objects) {
      const auto& model = item.cast<const pipeline::ObjectModel&>();
      set->emplace(model.obj_id, model);
    }
    return set;
  }
  throw py::type_error("objects: expected a posevote.ObjectSet or a list of posevote.ObjectModel");
}

}  // namespace posevote::python
