#include "posevote/io/model_check.h"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <string>

#include "posevote/geometry/mesh.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"

namespace posevote::io {
namespace {

constexpr double kModelCheckPi = 3.14159265358979323846;

// "%.3g"-style text of a length with its unit chosen for reading ("0.197 m", "4.2 mm").
std::string LengthText(double metres) {
  char text[48];
  if (std::abs(metres) >= 0.1 || metres == 0) {
    std::snprintf(text, sizeof(text), "%.4g m", metres);
  } else {
    std::snprintf(text, sizeof(text), "%.4g mm", metres * 1000);
  }
  return text;
}

std::string VectorText(const Eigen::Vector3d& v, double factor) {
  char text[96];
  std::snprintf(text, sizeof(text), "(%.6g, %.6g, %.6g)", v.x() * factor, v.y() * factor, v.z() * factor);
  return text;
}

std::string NumberText(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", value);
  return text;
}

// The unit a scale stands for ("millimetres"), or "" for any other scale.
std::string UnitOfScale(double scale) {
  if (scale == 0.001) return "millimetres";
  if (scale == 0.01) return "centimetres";
  if (scale == 1.0) return "metres";
  return "";
}

}  // namespace

util::Status ModelReport::status() const {
  if (refusal.empty()) return util::Status::Ok();
  return util::FailedPrecondition(file + ": " + refusal);
}

ModelReport CheckModel(MeshData& mesh, const ModelCheckOptions& options, const std::string& file) {
  PV_CHECK(std::isfinite(options.scale) && options.scale > 0);
  ModelReport report;
  report.file = file;
  report.scale = options.scale;
  report.scale_given = options.scale_given;
  report.num_vertices = static_cast<int>(mesh.vertices.rows());
  report.num_source_faces = mesh.num_source_faces;

  // Faces: drop those with a repeated index or a height under 1e-6 of their longest edge.
  geometry::TriangleMesh triangles{mesh.vertices, MeshFaces(mesh.faces.rows(), 3)};
  Eigen::Index kept = 0;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const int i0 = mesh.faces(f, 0), i1 = mesh.faces(f, 1), i2 = mesh.faces(f, 2);
    const Eigen::Vector3d a = mesh.vertices.row(i0).cast<double>().transpose();
    const Eigen::Vector3d b = mesh.vertices.row(i1).cast<double>().transpose();
    const Eigen::Vector3d c = mesh.vertices.row(i2).cast<double>().transpose();
    const double longest = std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const double twice_area = (b - a).cross(c - a).norm();
    if (i0 == i1 || i1 == i2 || i0 == i2 || !(twice_area > 1e-6 * longest)) {
      ++report.degenerate_faces;
      continue;
    }
    triangles.faces.row(kept++) = mesh.faces.row(f);
  }
  triangles.faces.conservativeResize(kept, 3);
  mesh.faces = triangles.faces;
  report.num_faces = static_cast<int>(kept);
  std::vector<bool> used(static_cast<std::size_t>(mesh.vertices.rows()), false);
  for (Eigen::Index f = 0; f < kept; ++f) {
    for (int i = 0; i < 3; ++i) used[static_cast<std::size_t>(mesh.faces(f, i))] = true;
  }
  for (const bool u : used) report.unused_vertices += u ? 0 : 1;

  // Normals: renormalise the stored ones, recompute those that are zero or not finite.
  const Points3f computed = geometry::VertexNormals(triangles);
  report.normals_in_file = mesh.normals.rows() > 0;
  if (!report.normals_in_file) {
    mesh.normals = computed;
    report.normals_recomputed = report.num_vertices;
  } else {
    for (Eigen::Index v = 0; v < mesh.normals.rows(); ++v) {
      const Eigen::Vector3d n = mesh.normals.row(v).cast<double>().transpose();
      const double length = n.norm();
      if (!std::isfinite(length) || length < 1e-6) {
        mesh.normals.row(v) = computed.row(v);  // may stay zero: counted below, not as recomputed
        report.normals_recomputed += computed.row(v).isZero(0) ? 0 : 1;
      } else if (std::abs(length - 1) > 1e-3) {
        mesh.normals.row(v) = (n / length).cast<float>().transpose();
        ++report.normals_renormalised;
      }
    }
  }

  for (Eigen::Index v = 0; v < mesh.normals.rows(); ++v) report.normals_zero += mesh.normals.row(v).isZero(0) ? 1 : 0;

  // Origin: the bounding-box centre, moved to zero with `center`.
  report.center_offset_m = geometry::BoundingBoxCenter(mesh.vertices);
  if (options.center) {
    const Eigen::RowVector3f shift = report.center_offset_m.cast<float>().transpose();
    mesh.vertices.rowwise() -= shift;
    report.centred = true;
  }
  const geometry::ModelInfo info = geometry::ComputeModelInfo(mesh.vertices);  // the one O(V²) step
  const double diameter = info.diameter;
  report.off_centre = report.center_offset_m.norm() > options.off_centre_fraction * diameter;
  report.diameter_m = info.diameter;
  report.min_m = info.bbox_min;
  report.size_m = info.bbox_max - info.bbox_min;
  report.signed_volume_m3 = geometry::SignedVolume(geometry::TriangleMesh{mesh.vertices, mesh.faces});

  // Units: what the extent suggests, among millimetres, metres and centimetres (in that order),
  // is the first unit that makes the object between 1 cm and 2 m across.
  const double file_diameter = report.diameter_m / options.scale;
  for (const double unit : {0.001, 1.0, 0.01}) {
    if (file_diameter * unit >= 0.01 && file_diameter * unit <= 2.0) {
      report.units = UnitOfScale(unit);
      break;
    }
  }
  const bool too_small = report.diameter_m < options.min_diameter_m;
  const bool too_large = report.diameter_m > options.max_diameter_m;
  if (too_small || too_large) {
    const bool in_dataset = options.dataset_obj_id > 0;
    const std::string scale_unit = UnitOfScale(options.scale);
    const std::string read_as = scale_unit.empty() ? "" : " (the file read as " + scale_unit + ")";
    std::string what = "diameter " + LengthText(report.diameter_m) +
                       (in_dataset ? " (the file read as millimetres, BOP's unit)"
                                   : " with --scale " + NumberText(options.scale) + read_as) +
                       " is " +
                       (too_small ? "under " + LengthText(options.min_diameter_m)
                                  : "over " + LengthText(options.max_diameter_m)) +
                       " across";
    const bool dataset_agrees =
        options.dataset_diameter_m > 0 &&
        std::abs(report.diameter_m - options.dataset_diameter_m) <= options.diameter_agreement * options.dataset_diameter_m;
    if (options.scale_given) {
      report.warnings.push_back(what + "; kept, since --scale was given");
    } else if (in_dataset && dataset_agrees) {
      report.warnings.push_back(what + "; kept, since models_info.json gives the same diameter (" +
                                LengthText(options.dataset_diameter_m) + ")");
    } else {
      std::string fix;
      const double unit = report.units == "metres" ? 1.0 : report.units == "centimetres" ? 0.01 : 0.001;
      const std::string suggests =
          report.units.empty()
              ? std::string()
              : "; the extent suggests " + report.units + " (diameter " + LengthText(file_diameter * unit) + ")";
      if (in_dataset) {
        // A dataset's poses and models_info.json are of the file as it is: never rescaled here.
        const std::filesystem::path root = std::filesystem::path(file).parent_path().parent_path();
        fix = suggests +
              (options.dataset_diameter_m > 0
                   ? "; models_info.json gives " + LengthText(options.dataset_diameter_m)
                   : std::string()) +
              "; a dataset's models are in millimetres and are not rescaled on reading: rewrite the file with "
              "`posevote dataset add-object " +
              root.string() + " " + file + " --scale " + (report.units.empty() ? "S" : NumberText(unit)) +
              " --obj-id " + std::to_string(options.dataset_obj_id) + " --replace`" +
              (report.units.empty() ? " (S: the metres per file unit)" : "");
      } else if (!report.units.empty()) {
        fix = suggests + ": pass --scale " + NumberText(unit) + " if the file is in " + report.units +
              ", or --scale S with the metres per file unit";
      } else {
        fix = "; pass --scale S with the metres per file unit (0.001 for millimetres, 1 for metres)";
      }
      report.refusal = what + fix;
    }
  }
  if (report.num_faces == 0 && report.refusal.empty()) {
    report.refusal = "no face is left once the " + std::to_string(report.degenerate_faces) +
                     " degenerate ones are dropped (every face has a repeated vertex or no area)";
  }

  if (report.off_centre) {
    const double percent = diameter > 0 ? 100 * report.center_offset_m.norm() / diameter : 0;
    report.warnings.push_back("the origin is " + LengthText(report.center_offset_m.norm()) +
                              " from the bounding-box centre (" + std::to_string(static_cast<long>(std::lround(percent))) +
                              "% of the diameter; centre " +
                              VectorText(report.center_offset_m, 1000) + " mm)" +
                              (report.centred ? ": moved the origin there (--center)"
                               : options.dataset_obj_id > 0
                                   ? "; kept: the dataset's poses refer to the file's origin (BOP models are "
                                     "centred on the box centre)"
                                   : "; BOP models are centred there: --center moves the origin where a "
                                     "model file is written"));
  }
  if (report.degenerate_faces > 0) {
    report.warnings.push_back("dropped " + std::to_string(report.degenerate_faces) +
                              " degenerate face(s) (a repeated vertex or no area)");
  }
  if (report.normals_in_file && report.normals_renormalised > 0) {
    report.warnings.push_back("renormalised " + std::to_string(report.normals_renormalised) +
                              " normal(s) that were not unit length");
  }
  if (report.normals_in_file && report.normals_recomputed > 0) {
    report.warnings.push_back("recomputed " + std::to_string(report.normals_recomputed) +
                              " zero or non-finite normal(s) from the faces");
  }
  if (report.normals_zero > 0) {
    report.warnings.push_back(std::to_string(report.normals_zero) +
                              " normal(s) are zero: the vertex is in no face, or its faces cancel (a face repeated "
                              "with the opposite winding)");
  }
  if (report.signed_volume_m3 < 0) {
    report.warnings.push_back("the faces are wound inwards (signed volume " + NumberText(report.signed_volume_m3 * 1e6) +
                              " cm³): normals computed from them point inwards");
  }
  if (report.unused_vertices > 0) {
    report.warnings.push_back(std::to_string(report.unused_vertices) +
                              " vertices are in no face (kept: they count in the diameter and the keypoints)");
  }
  return report;
}

util::Result<CheckedModel> ReadCheckedModel(const std::filesystem::path& path, const ModelCheckOptions& options) {
  if (!std::isfinite(options.scale) || !(options.scale > 0)) {
    return util::InvalidArgument(path.string() + ": --scale must be finite and > 0, got " + NumberText(options.scale));
  }
  PlyReadOptions read;
  read.scale = options.scale;
  util::Result<MeshData> mesh = ReadPly(path, read);
  if (!mesh.ok()) return mesh.status();
  CheckedModel checked;
  checked.mesh = std::move(mesh).value();
  checked.report = CheckModel(checked.mesh, options, path.string());
  return checked;
}

util::Result<CheckedModel> ReadDatasetModel(const std::filesystem::path& path, const BopModelInfo& info) {
  ModelCheckOptions options;  // millimetres, not centred
  options.dataset_obj_id = info.obj_id;
  options.dataset_diameter_m = info.diameter_m;
  util::Result<CheckedModel> checked = ReadCheckedModel(path, options);
  if (!checked.ok()) return checked.status();
  if (!checked->report.ok()) return checked->report.status();
  return checked;
}

std::string FormatModelReport(const ModelReport& r) {
  std::string text = r.file + "\n";
  text += "  vertices  " + std::to_string(r.num_vertices) + ", faces " + std::to_string(r.num_faces) + " (" +
          std::to_string(r.num_source_faces) + " in the file, " + std::to_string(r.degenerate_faces) +
          " degenerate dropped)\n";
  const std::string unit = UnitOfScale(r.scale);
  text += "  units     metres = file units × " + NumberText(r.scale) + (unit.empty() ? "" : " (" + unit + ")") +
          (r.scale_given ? ", given" : ", the default") +
          (r.units.empty() ? "; the extent suggests no common unit" : "; the extent suggests " + r.units) + "\n";
  text += "  diameter  " + LengthText(r.diameter_m) + "; box min " + VectorText(r.min_m, 1000) + " mm, size " +
          VectorText(r.size_m, 1000) + " mm\n";
  text += "  origin    box centre at " + VectorText(r.center_offset_m, 1000) + " mm in the file's frame" +
          (r.centred ? ", moved to the origin" : r.off_centre ? ", off-centre" : ", centred") + "\n";
  text += "  normals   " +
          (r.normals_in_file ? std::to_string(r.normals_renormalised) + " renormalised, " +
                                   std::to_string(r.normals_recomputed) + " recomputed of " +
                                   std::to_string(r.num_vertices) + " in the file"
                             : std::string("none in the file: computed from the faces")) +
          "\n";
  for (const std::string& warning : r.warnings) text += "  warning: " + warning + "\n";
  text += r.ok() ? std::string("  ok\n") : "  refused: " + r.refusal + "\n";
  return text;
}

BopModelInfo ModelInfoFromReport(int obj_id, const ModelReport& report) {
  BopModelInfo info;
  info.obj_id = obj_id;
  info.diameter_m = report.diameter_m;
  info.min_m = report.min_m;
  info.size_m = report.size_m;
  return info;
}

namespace {

// A rotation axis "x", "y", "z" or "a,b,c" (not zero), normalised; false when it is neither.
bool ParseSymmetryAxis(std::string_view text, Eigen::Vector3d& axis) {
  if (text == "x" || text == "y" || text == "z") {
    axis = Eigen::Vector3d::Unit(text[0] - 'x');
    return true;
  }
  const std::vector<std::string> parts = util::Split(text, ',');
  if (parts.size() != 3) return false;
  for (int i = 0; i < 3; ++i) {
    char* end = nullptr;
    axis[i] = std::strtod(parts[static_cast<std::size_t>(i)].c_str(), &end);
    if (parts[static_cast<std::size_t>(i)].empty() || *end != '\0' || !std::isfinite(axis[i])) return false;
  }
  if (!(axis.norm() > 0)) return false;
  axis.normalize();
  return true;
}

// Entries within 1e-12 of a multiple of 0.5 are snapped to it (cos and sin of the usual angles).
Eigen::Matrix3d SnapRotation(Eigen::Matrix3d r) {
  for (int i = 0; i < 9; ++i) {
    const double snapped = std::round(r.data()[i] * 2) / 2;
    if (std::abs(r.data()[i] - snapped) < 1e-12) r.data()[i] = snapped;
  }
  return r;
}

}  // namespace

util::Status ParseSymmetrySpecs(const std::vector<std::string>& specs, BopModelInfo& info) {
  info.symmetries_continuous.clear();
  info.symmetries_discrete.clear();
  std::vector<Eigen::Matrix3d> generators;
  const auto bad = [](const std::string& spec, const std::string& why) {
    return util::InvalidArgument("--symmetry '" + spec + "': " + why +
                                 " (expected continuous:AXIS or discrete:AXISDEG, AXIS x, y, z or a,b,c; e.g. "
                                 "continuous:z, discrete:x180, discrete:0,1,1:90)");
  };
  for (const std::string& spec : specs) {
    if (util::StartsWith(spec, "continuous:")) {
      BopContinuousSymmetry symmetry;
      if (!ParseSymmetryAxis(std::string_view(spec).substr(11), symmetry.axis)) return bad(spec, "not an axis");
      info.symmetries_continuous.push_back(symmetry);
      continue;
    }
    if (!util::StartsWith(spec, "discrete:")) return bad(spec, "unknown kind");
    const std::string rest = spec.substr(9);
    std::string axis_text, degrees_text;
    const std::size_t colon = rest.rfind(':');
    if (colon != std::string::npos) {
      axis_text = rest.substr(0, colon);
      degrees_text = rest.substr(colon + 1);
    } else if (!rest.empty()) {
      axis_text = rest.substr(0, 1);
      degrees_text = rest.substr(1);
    }
    Eigen::Vector3d axis;
    if (!ParseSymmetryAxis(axis_text, axis)) return bad(spec, "not an axis");
    char* end = nullptr;
    const double degrees = std::strtod(degrees_text.c_str(), &end);
    const double steps = 360 / degrees;
    if (degrees_text.empty() || *end != '\0' || !(degrees > 0) || !(degrees < 360) ||
        std::abs(steps - std::round(steps)) > 1e-9) {
      return bad(spec, "the angle must be 360/n degrees for an integer n ≥ 2, got '" + degrees_text + "'");
    }
    generators.push_back(SnapRotation(Eigen::AngleAxisd(degrees * kModelCheckPi / 180, axis).toRotationMatrix()));
  }
  // The group the discrete rotations generate: products until nothing new appears.
  std::vector<Eigen::Matrix3d> group = {Eigen::Matrix3d::Identity()};
  for (std::size_t next = 0; next < group.size(); ++next) {
    for (const Eigen::Matrix3d& g : generators) {
      const Eigen::Matrix3d product = SnapRotation(g * group[next]);
      bool known = false;
      for (const Eigen::Matrix3d& h : group) known = known || (product - h).cwiseAbs().maxCoeff() < 1e-9;
      if (known) continue;
      if (group.size() == 360) {
        return util::InvalidArgument("--symmetry: the discrete rotations generate more than 360 elements (a "
                                     "continuous symmetry, or axes that do not form a finite group)");
      }
      group.push_back(product);
    }
  }
  for (std::size_t i = 1; i < group.size(); ++i) {
    geometry::Rigid3d symmetry;
    symmetry.rotation = group[i];
    info.symmetries_discrete.push_back(symmetry);
  }
  return util::Status::Ok();
}

}  // namespace posevote::io
