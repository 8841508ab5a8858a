// Metrics (eval/metrics.h, eval/bop_errors.h), dataset scoring (eval/evaluation.h), the BOP
// reader (io/bop.h), BOP result CSVs (io/results.h) and synthetic scenes
// (synth/*.h).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <limits>

#include "common.h"
#include "posevote/eval/bop_errors.h"
#include "posevote/eval/evaluation.h"
#include "posevote/eval/metrics.h"
#include "posevote/io/bop.h"
#include "posevote/io/results.h"
#include "posevote/synth/scene.h"
#include "posevote/synth/dataset.h"

namespace posevote::python {

std::shared_ptr<const pipeline::ObjectSet> ObjectsOf(const py::handle& objects);  // pipeline.cc

namespace {

Points3f ModelPoints(const py::handle& object) {
  FloatArray a(object, "model_points");
  a.RequireShape({-1, 3}, "an (N, 3) array of model points");
  if (a.shape(0) == 0) a.ShapeError("at least one model point");
  a.RequireFinite();
  return ToPoints3f(a);
}

std::vector<geometry::Rigid3d> Symmetries(const py::handle& object) {
  std::vector<geometry::Rigid3d> out;
  if (object.is_none()) {
    out.emplace_back();  // identity
    return out;
  }
  FloatArray a(object, "symmetries");
  if (a.ndim() != 3 || a.shape(0) == 0 || (a.shape(1) != 4 && a.shape(1) != 3) || a.shape(2) != 4) {
    a.ShapeError("an (S, 4, 4) array of obj_from_obj transforms, S ≥ 1");
  }
  a.RequireFinite();
  for (py::ssize_t s = 0; s < a.shape(0); ++s) {
    geometry::Rigid3d t;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) t.rotation(i, j) = a.Get(s, i, j);
      t.translation[i] = a.Get(s, i, 3);
    }
    out.push_back(t);
  }
  return out;
}

py::array_t<double> SymmetriesArray(const std::vector<geometry::Rigid3d>& symmetries) {
  py::array_t<double> out({static_cast<py::ssize_t>(symmetries.size()), py::ssize_t{4}, py::ssize_t{4}});
  auto r = out.mutable_unchecked<3>();
  for (std::size_t s = 0; s < symmetries.size(); ++s) {
    const Eigen::Matrix4d m = symmetries[s].ToMatrix();
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) r(s, i, j) = m(i, j);
  }
  return out;
}

py::dict CameraDict(const geometry::CameraIntrinsics& c) {
  py::dict d;
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = c.fx;
  k(1, 1) = c.fy;
  k(0, 2) = c.cx;
  k(1, 2) = c.cy;
  d["K"] = ToNumpy(k);
  d["width"] = c.width;
  d["height"] = c.height;
  return d;
}

py::dict ModelInfoDict(const io::BopModelInfo& info) {
  py::dict d;
  d["obj_id"] = info.obj_id;
  d["diameter"] = info.diameter_m;
  d["min"] = ToNumpy(info.min_m);
  d["size"] = ToNumpy(info.size_m);
  d["symmetric"] = info.symmetric();
  d["symmetries_discrete"] = SymmetriesArray(info.symmetries_discrete);
  py::list continuous;
  for (const auto& c : info.symmetries_continuous) {
    py::dict e;
    e["axis"] = ToNumpy(c.axis);
    e["offset"] = ToNumpy(c.offset_m);
    continuous.append(e);
  }
  d["symmetries_continuous"] = continuous;
  return d;
}

py::dict ImageInfoDict(const io::BopImageInfo& info) {
  py::dict d;
  d["scene_id"] = info.scene_id;
  d["im_id"] = info.im_id;
  d["camera"] = CameraDict(info.camera);
  d["depth_scale"] = info.depth_scale;
  d["cam_from_world"] = info.cam_from_world ? py::object(PoseMatrix(*info.cam_from_world)) : py::object(py::none());
  py::list gts;
  for (std::size_t i = 0; i < info.ground_truth.size(); ++i) {
    const io::BopGroundTruth& gt = info.ground_truth[i];
    py::dict g;
    g["gt_id"] = static_cast<int>(i);
    g["obj_id"] = gt.obj_id;
    g["R"] = ToNumpy(gt.cam_from_obj.rotation);
    g["t"] = ToNumpy(gt.cam_from_obj.translation);
    if (gt.info) {
      g["visib_fract"] = gt.info->visib_fract;
      g["px_count_visib"] = gt.info->px_count_visib;
      g["bbox_obj"] = gt.info->bbox_obj;
      g["bbox_visib"] = gt.info->bbox_visib;
    }
    gts.append(g);
  }
  d["ground_truth"] = gts;
  return d;
}

py::dict MeshDict(const io::MeshData& mesh) {
  py::dict d;
  d["vertices"] = ToNumpy(mesh.vertices);
  py::array_t<int> faces({mesh.faces.rows(), Eigen::Index{3}});
  auto r = faces.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < mesh.faces.rows(); ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = mesh.faces(i, j);
  d["faces"] = faces;
  d["normals"] = ToNumpy(mesh.normals);
  return d;
}

py::dict FrameDict(const pipeline::Frame& frame) {
  py::dict d;
  d["rgb"] = ToNumpy(frame.rgb);
  d["depth"] = ToNumpy(frame.depth);
  d["label_map"] = ToNumpy(frame.label_map);
  d["camera"] = CameraDict(frame.camera);
  d["K"] = d["camera"]["K"];
  d["frame_id"] = frame.frame_id;
  py::list gts;
  for (const auto& gt : frame.ground_truth) {
    gts.append(py::make_tuple(gt.obj_id, ToNumpy(gt.cam_from_obj.rotation), ToNumpy(gt.cam_from_obj.translation)));
  }
  d["ground_truth"] = gts;
  return d;
}

py::dict ReportDict(const eval::EvaluationReport& r) {
  py::dict d;
  d["images"] = r.images;
  d["targets"] = r.targets;
  d["instances"] = r.instances;
  d["results_read"] = r.results_read;
  d["results_scored"] = r.results_scored;
  d["results_unused"] = r.results_unused;
  d["targets_from_file"] = r.targets_from_file;
  d["symmetric_obj_ids"] = r.symmetric_obj_ids;
  d["add_s_auc_all"] = r.add_s_auc_all;
  d["add_or_adds_auc_all"] = r.add_or_adds_auc_all;
  d["add_s_auc_average"] = r.add_s_auc_average;
  d["add_or_adds_auc_average"] = r.add_or_adds_auc_average;
  d["add_or_adds_accuracy"] = r.add_or_adds_accuracy;
  d["ar_vsd"] = r.bop.ar_vsd;
  d["ar_mssd"] = r.bop.ar_mssd;
  d["ar_mspd"] = r.bop.ar_mspd;
  d["ar"] = r.bop.ar;
  d["vsd_computed"] = r.vsd_computed;
  py::list objects;
  for (const auto& o : r.objects) {
    py::dict e;
    e["obj_id"] = o.obj_id;
    e["symmetric"] = o.symmetric;
    e["diameter"] = o.diameter_m;
    e["instances"] = o.instances;
    e["estimates"] = o.estimates;
    e["add_s_auc"] = o.add_s_auc;
    e["add_or_adds_auc"] = o.add_or_adds_auc;
    e["add_or_adds_accuracy"] = o.add_or_adds_accuracy;
    e["ar_vsd"] = o.ar_vsd;
    e["ar_mssd"] = o.ar_mssd;
    e["ar_mspd"] = o.ar_mspd;
    e["ar"] = o.ar;
    objects.append(e);
  }
  d["objects"] = objects;
  py::list instances;
  for (const auto& s : r.instance_scores) {
    py::dict e;
    e["scene_id"] = s.scene_id;
    e["im_id"] = s.im_id;
    e["obj_id"] = s.obj_id;
    e["gt_id"] = s.gt_id;
    e["visib_fract"] = s.visib_fract;
    e["add_s"] = s.add_s_m;
    e["add_or_adds"] = s.add_or_adds_m;
    e["add_or_adds_correct"] = s.add_or_adds_correct;
    instances.append(e);
  }
  d["instance_scores"] = instances;
  return d;
}

io::BopResult ResultFromDict(const py::handle& item, std::size_t index) {
  const std::string name = "results[" + std::to_string(index) + "]";
  if (!py::isinstance<py::dict>(item)) throw py::type_error(name + ": expected a dict with scene_id, im_id, obj_id, score, R, t");
  py::dict d = py::reinterpret_borrow<py::dict>(item);
  for (const char* key : {"scene_id", "im_id", "obj_id", "R", "t"}) {
    if (!d.contains(key)) throw py::value_error(name + ": missing key '" + key + "'");
  }
  io::BopResult r;
  r.scene_id = d["scene_id"].cast<int>();
  r.im_id = d["im_id"].cast<int>();
  r.obj_id = d["obj_id"].cast<int>();
  r.score = d.contains("score") ? d["score"].cast<double>() : 1.0;
  r.cam_from_obj = ToRigid(d["R"], d["t"], name);
  r.time_s = d.contains("time") ? d["time"].cast<double>() : -1.0;
  return r;
}

py::dict ResultToDict(const io::BopResult& r) {
  py::dict d;
  d["scene_id"] = r.scene_id;
  d["im_id"] = r.im_id;
  d["obj_id"] = r.obj_id;
  d["score"] = r.score;
  d["R"] = ToNumpy(r.cam_from_obj.rotation);
  d["t"] = ToNumpy(r.cam_from_obj.translation);
  d["time"] = r.time_s;
  return d;
}

class PyBopDataset {
 public:
  PyBopDataset(const std::string& root, const std::string& split, const std::string& camera_file,
               const std::string& models_dir) {
    io::BopDatasetOptions options;
    options.split = split;
    options.camera_file = camera_file;
    options.models_dir = models_dir;
    util::Result<io::BopDataset> opened = util::Internal("not run");
    {
      py::gil_scoped_release release;
      opened = io::BopDataset::Open(root, options);
    }
    dataset_ = std::make_shared<io::BopDataset>(ValueOrThrow(std::move(opened)));
  }
  const io::BopDataset& get() const { return *dataset_; }

 private:
  std::shared_ptr<io::BopDataset> dataset_;
};

}  // namespace

void BindData(py::module_& m) {
  // --- metrics ---
  const char* pose_args = "R_est, t_est, R_gt, t_gt: the poses cam_from_obj (3×3, 3-vector; metres).";
  m.def(
      "add",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        py::gil_scoped_release release;
        return eval::AddError(p, e, g);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"),
      (std::string("ADD (m): mean distance between corresponding model points under both poses. ") + pose_args).c_str());
  m.def(
      "adds",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        py::gil_scoped_release release;
        return eval::AddSError(p, e, g);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"),
      (std::string("ADD-S (m): each GT-posed point to its nearest estimate-posed point, averaged (exact k-d tree). ") +
       pose_args)
          .c_str());
  m.def(
      "add_or_adds",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg,
         bool symmetric) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        py::gil_scoped_release release;
        return eval::AddOrAddSError(p, e, g, symmetric);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"),
      py::arg("symmetric"), "ADD(-S) (m): ADD-S for a symmetric object, ADD otherwise.");
  m.def(
      "rotation_error_deg",
      [](const py::handle& re, const py::handle& rg) {
        return eval::RotationErrorDeg(ToMatrix3d(re, "R_est"), ToMatrix3d(rg, "R_gt"));
      },
      py::arg("R_est"), py::arg("R_gt"), "Angle of R_est·R_gtᵀ in degrees, [0, 180].");
  m.def(
      "translation_error",
      [](const py::handle& te, const py::handle& tg) {
        return eval::TranslationErrorM(ToVector3d(te, "t_est"), ToVector3d(tg, "t_gt"));
      },
      py::arg("t_est"), py::arg("t_gt"), "‖t_est − t_gt‖ (m).");
  m.def(
      "ycb_video_auc",
      [](const py::handle& distances, double max_threshold_m) {
        const std::vector<double> d = ToDoubleVector(distances, "distances");
        return eval::YcbVideoAuc(d, max_threshold_m);
      },
      py::arg("distances"), py::arg("max_threshold") = 0.1,
      "The YCB-Video AUC (percent) of ADD or ADD-S distances (m) up to max_threshold (m), as\n"
      "PVN3D/FFB6D's cal_auc computes it; missed detections as inf (NaN counts as inf).");
  m.def(
      "accuracy_below",
      [](const py::handle& errors, double threshold) {
        const std::vector<double> e = ToDoubleVector(errors, "errors");
        return eval::AccuracyBelow(e, threshold);
      },
      py::arg("errors"), py::arg("threshold"), "Fraction of errors strictly below threshold (NaN is wrong).");
  m.def(
      "mssd",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg,
         const py::handle& symmetries) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        const auto s = Symmetries(symmetries);
        py::gil_scoped_release release;
        return eval::MssdError(p, e, g, s);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"),
      py::arg("symmetries") = py::none(),
      "MSSD (m) [BOP'19]: min over symmetries (S, 4, 4) (default: identity only) of the max point distance.");
  m.def(
      "mspd",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg,
         const py::handle& k, const py::handle& symmetries) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        const auto s = Symmetries(symmetries);
        const auto camera = ToCamera(k, 0, 0, "K");
        py::gil_scoped_release release;
        return eval::MspdError(p, e, g, s, camera);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"), py::arg("K"),
      py::arg("symmetries") = py::none(),
      "MSPD (px) [BOP'19] through the pinhole K (3×3), without the 640/width rescaling of scoring.");
  m.def(
      "proj",
      [](const py::handle& pts, const py::handle& re, const py::handle& te, const py::handle& rg, const py::handle& tg,
         const py::handle& k) {
        const Points3f p = ModelPoints(pts);
        const auto e = ToRigid(re, te, "R_est, t_est"), g = ToRigid(rg, tg, "R_gt, t_gt");
        const auto camera = ToCamera(k, 0, 0, "K");
        py::gil_scoped_release release;
        return eval::ProjError(p, e, g, camera);
      },
      py::arg("model_points"), py::arg("R_est"), py::arg("t_est"), py::arg("R_gt"), py::arg("t_gt"), py::arg("K"),
      "proj (px), the 2D projection metric (bop_toolkit's pose_error.proj; LineMOD's, correct below 5 px):\n"
      "the mean over the model points of the distance between their projections through K (3×3)\n"
      "under the two poses. No symmetries.");
  m.def(
      "vsd",
      [](const py::handle& depth_test, const py::handle& depth_est, const py::handle& depth_gt, const py::handle& k,
         double diameter, double delta, const py::handle& taus, bool normalized_by_diameter) {
        const cv::Mat dt = ToMat(depth_test, CV_32FC1, "depth_test");
        const cv::Mat de = ToMat(depth_est, CV_32FC1, "depth_est");
        const cv::Mat dg = ToMat(depth_gt, CV_32FC1, "depth_gt");
        if (de.size() != dt.size() || dg.size() != dt.size()) {
          throw py::value_error("depth_est, depth_gt: expected the size of depth_test");
        }
        const auto camera = ToCamera(k, dt.cols, dt.rows, "K");
        eval::VsdOptions options;
        options.delta_m = delta;
        if (!taus.is_none()) options.taus = ToDoubleVector(taus, "taus");
        options.normalized_by_diameter = normalized_by_diameter;
        if (!(diameter > 0)) throw py::value_error("diameter: expected a positive diameter (m)");
        py::gil_scoped_release release;
        return eval::VsdFromDepth(dt, de, dg, camera, diameter, options);
      },
      py::arg("depth_test"), py::arg("depth_est"), py::arg("depth_gt"), py::arg("K"), py::arg("diameter"),
      py::arg("delta") = 0.015, py::arg("taus") = py::none(), py::arg("normalized_by_diameter") = true,
      "VSD [BOP'19] from three depth images (metres, float32 (H, W)): one error per τ (default the\n"
      "BOP'19 τ list 0.05…0.5), δ = delta (m).");
  m.def("bop_fraction_list", &eval::BopFractionList, "The BOP'19 τ and θ values {0.05, …, 0.50}.");
  m.def("bop_mspd_thresholds", &eval::BopMspdThresholds, "The BOP'19 MSPD thresholds {5, …, 50} px.");

  // --- BOP results and scoring ---
  m.def(
      "read_bop_results",
      [](const std::filesystem::path& path) {
        util::Result<std::vector<io::BopResult>> read = util::Internal("not run");
        {
          py::gil_scoped_release release;
          read = io::ReadBopResults(path);
        }
        py::list out;
        for (const auto& r : ValueOrThrow(std::move(read))) out.append(ResultToDict(r));
        return out;
      },
      py::arg("path"), "A BOP'19 results CSV as a list of dicts (scene_id, im_id, obj_id, score, R, t (m), time).");
  m.def(
      "write_bop_results",
      [](const std::filesystem::path& path, const py::iterable& results) {
        std::vector<io::BopResult> rs;
        std::size_t i = 0;
        for (auto item : results) rs.push_back(ResultFromDict(item, i++));
        py::gil_scoped_release release;
        OkOrThrow(io::WriteBopResults(path, rs));
      },
      py::arg("path"), py::arg("results"), "Writes dicts as read_bop_results returns them (t in metres) as a BOP'19 CSV.");

  py::class_<PyBopDataset>(m, "BopDataset", "A BOP dataset on disk (lazy: scene files are parsed on first use).")
      .def(py::init<const std::string&, const std::string&, const std::string&, const std::string&>(), py::arg("root"),
           py::arg("split") = "test", py::arg("camera_file") = "", py::arg("models_dir") = "models")
      .def_property_readonly("root", [](const PyBopDataset& d) { return d.get().root().string(); })
      .def_property_readonly("split", [](const PyBopDataset& d) { return d.get().options().split; })
      .def_property_readonly("camera",
                             [](const PyBopDataset& d) {
                               py::dict c = CameraDict(d.get().camera().intrinsics);
                               c["depth_scale"] = d.get().camera().depth_scale ? py::object(py::float_(*d.get().camera().depth_scale))
                                                                               : py::object(py::none());
                               return c;
                             })
      .def_property_readonly("model_infos",
                             [](const PyBopDataset& d) {
                               py::dict out;
                               for (const auto& [id, info] : d.get().model_infos()) out[py::int_(id)] = ModelInfoDict(info);
                               return out;
                             })
      .def_property_readonly("scene_ids", [](const PyBopDataset& d) { return d.get().scene_ids(); })
      .def(
          "image_ids", [](const PyBopDataset& d, int scene) { return ValueOrThrow(d.get().ImageIds(scene)); },
          py::arg("scene_id"))
      .def(
          "image_info", [](const PyBopDataset& d, int scene, int im) { return ImageInfoDict(ValueOrThrow(d.get().ImageInfo(scene, im))); },
          py::arg("scene_id"), py::arg("im_id"), "Annotations of one image: camera, depth_scale, ground_truth list.")
      .def(
          "load_frame",
          [](const PyBopDataset& d, int scene, int im, bool rgb, bool depth, bool masks, bool masks_visib) {
            io::BopFrameOptions options;
            options.rgb = rgb;
            options.depth = depth;
            options.masks = masks;
            options.masks_visib = masks_visib;
            util::Result<io::BopFrame> frame = util::Internal("not run");
            {
              py::gil_scoped_release release;
              frame = d.get().LoadFrame(scene, im, options);
            }
            io::BopFrame f = ValueOrThrow(std::move(frame));
            py::dict out = ImageInfoDict(f.info);
            out["rgb"] = ToNumpy(f.rgb);
            out["depth"] = ToNumpy(f.depth);
            out["K"] = out["camera"]["K"];
            py::list ms, mv;
            for (const auto& mask : f.masks) ms.append(ToNumpy(mask));
            for (const auto& mask : f.masks_visib) mv.append(ToNumpy(mask));
            out["masks"] = ms;
            out["masks_visib"] = mv;
            return out;
          },
          py::arg("scene_id"), py::arg("im_id"), py::kw_only(), py::arg("rgb") = true, py::arg("depth") = true,
          py::arg("masks") = false, py::arg("masks_visib") = false,
          "image_info plus rgb (H, W, 3) uint8, depth (H, W) float32 metres, masks (uint8 0/255 per instance).")
      .def(
          "load_model", [](const PyBopDataset& d, int obj_id) { return MeshDict(ValueOrThrow(d.get().LoadModel(obj_id))); },
          py::arg("obj_id"), "The model mesh in metres: vertices (V, 3), faces (F, 3), normals.")
      .def(
          "symmetries",
          [](const PyBopDataset& d, int obj_id, double step) {
            auto it = d.get().model_infos().find(obj_id);
            if (it == d.get().model_infos().end()) ThrowStatus(util::NotFound("obj_id " + std::to_string(obj_id) + " is not in models_info.json"));
            return SymmetriesArray(eval::SymmetryTransformations(it->second, step));
          },
          py::arg("obj_id"), py::arg("max_sym_disc_step") = 0.01,
          "bop_toolkit's symmetry transformations of an object, (S, 4, 4), identity first (for mssd/mspd).")
      .def(
          "targets",
          [](const PyBopDataset& d, const std::string& file) {
            py::list out;
            for (const auto& t : ValueOrThrow(d.get().LoadTargets(file))) {
              py::dict e;
              e["scene_id"] = t.scene_id;
              e["im_id"] = t.im_id;
              e["obj_id"] = t.obj_id;
              e["inst_count"] = t.inst_count;
              out.append(e);
            }
            return out;
          },
          py::arg("file") = "test_targets_bop19.json")
      .def(
          "evaluate",
          [](const PyBopDataset& d, const py::object& results, bool vsd, const py::object& symmetric_obj_ids,
             int num_threads, const py::object& images) {
            std::vector<io::BopResult> rs;
            if (py::isinstance<py::str>(results) || py::hasattr(results, "__fspath__")) {
              const std::string path = py::str(py::module_::import("os").attr("fspath")(results)).cast<std::string>();
              py::gil_scoped_release release;
              rs = ValueOrThrow(io::ReadBopResults(path));
            } else {
              std::size_t i = 0;
              for (auto item : results) rs.push_back(ResultFromDict(item, i++));
            }
            eval::EvaluationOptions options;
            options.vsd = vsd;
            options.num_threads = num_threads;
            if (!symmetric_obj_ids.is_none()) options.symmetric_obj_ids = symmetric_obj_ids.cast<std::vector<int>>();
            if (!images.is_none()) options.images = images.cast<std::vector<std::pair<int, int>>>();
            util::Result<eval::EvaluationReport> report = util::Internal("not run");
            {
              py::gil_scoped_release release;
              report = eval::EvaluateBopResults(d.get(), rs, options);
            }
            return ReportDict(ValueOrThrow(std::move(report)));
          },
          py::arg("results"), py::kw_only(), py::arg("vsd") = true, py::arg("symmetric_obj_ids") = py::none(),
          py::arg("num_threads") = 0, py::arg("images") = py::none(),
          "Scores a BOP'19 results CSV (a path) or a list of result dicts against this split: ADD-S and\n"
          "ADD(-S) AUC (All and Average), ADD(-S) < 0.1 d, AR_VSD, AR_MSSD, AR_MSPD, AR, per object and\n"
          "per instance (docs/metrics.md). vsd=False skips VSD (AR then excludes it as 0).")
      .def(
          "objects",
          [](const PyBopDataset& d, int num_keypoints) {
            return py::module_::import("posevote").attr("ObjectSet").attr("load")(
                (d.get().root() / d.get().options().models_dir).string(), num_keypoints);
          },
          py::arg("num_keypoints") = 8, "ObjectSet.load of this dataset's models folder.");

  // --- synthetic scenes ---
  m.def(
      "synth",
      [](const std::string& out, int scenes, int frames, std::uint64_t seed, int width, int height,
         const py::object& min_objects, const py::object& max_objects, int num_threads, const std::string& models_dir,
         const std::vector<int>& objects, bool builtin, int instances) {
        synth::SyntheticDatasetOptions o;
        o.num_scenes = scenes;
        o.frames_per_scene = frames;
        o.seed = seed;
        o.width = width;
        o.height = height;
        // Given or not, as the command's --min-objects / --max-objects: a value given that there
        // are not enough objects for is an error (min) or lowered with a warning (max); only the
        // defaults adapt silently.
        if (!min_objects.is_none()) {
          o.min_objects = min_objects.cast<int>();
          o.min_objects_given = true;
        }
        if (!max_objects.is_none()) {
          o.max_objects = max_objects.cast<int>();
          o.max_objects_given = true;
        }
        o.num_threads = num_threads;
        o.models_dir = models_dir;
        o.objects = objects;
        o.builtin = builtin;
        o.instances = instances;
        std::vector<std::string> warnings;  // collected without the GIL, raised as Python warnings after
        o.warning = [&warnings](const std::string& line) { warnings.push_back(line); };
        util::Result<synth::SyntheticDatasetSummary> summary = util::Internal("not run");
        {
          py::gil_scoped_release release;
          summary = synth::GenerateSyntheticDataset(out, o);
        }
        const py::object warn = py::module_::import("warnings").attr("warn");
        for (const std::string& line : warnings) warn(line, py::module_::import("builtins").attr("UserWarning"), 2);
        const auto s = ValueOrThrow(std::move(summary));
        py::dict d;
        d["num_objects"] = s.num_objects;
        d["num_frames"] = s.num_frames;
        d["num_instances"] = s.num_instances;
        d["num_occluded"] = s.num_occluded;
        d["seconds"] = s.seconds;
        d["warnings"] = warnings;
        return d;
      },
      py::arg("out"), py::kw_only(), py::arg("scenes") = 1, py::arg("frames") = 10, py::arg("seed") = 0,
      py::arg("width") = 640, py::arg("height") = 480, py::arg("min_objects") = py::none(),
      py::arg("max_objects") = py::none(), py::arg("num_threads") = 1, py::arg("models_dir") = "",
      py::arg("objects") = std::vector<int>{}, py::arg("builtin") = true, py::arg("instances") = 1,
      "Writes a synthetic BOP dataset (split 'test') to `out`, as `posevote synth` (docs/synth.md): "
      "min_objects / max_objects as --min-objects / --max-objects (None: the command's defaults; a "
      "min_objects above the objects there are raises ValueError, a max_objects above them is lowered "
      "with a UserWarning), objects as --objects, builtin=False as --no-builtin, instances as --instances. "
      "Every warning is raised as a UserWarning and listed under 'warnings' of the returned dict.");
  m.def(
      "render_synthetic_frame",
      [](const py::handle& objects, std::uint64_t seed, int width, int height, int objects_per_frame,
         double depth_noise_m) {
        auto set = ObjectsOf(objects);
        synth::SyntheticSceneOptions options = synth::SceneOptionsForImage(width, height);
        options.objects_per_frame = objects_per_frame;
        options.depth_noise_m = depth_noise_m;
        util::Result<pipeline::Frame> frame = util::Internal("not run");
        {
          py::gil_scoped_release release;
          frame = synth::RenderSyntheticFrame(*set, options, seed);
        }
        return FrameDict(ValueOrThrow(std::move(frame)));
      },
      py::arg("objects"), py::arg("seed"), py::kw_only(), py::arg("width") = 640, py::arg("height") = 480,
      py::arg("objects_per_frame") = 0, py::arg("depth_noise_m") = 0.0,
      "One seeded synthetic RGB-D frame of `objects` (ObjectSet.synthetic): rgb, depth (m), K,\n"
      "label_map (obj id per pixel), ground_truth [(obj_id, R, t)], frame_id.");
}

}  // namespace posevote::python
