#include "posevote/synth/dataset.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <charconv>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "posevote/geometry/mesh.h"
#include "posevote/io/bop_writer.h"
#include "posevote/io/dataset_objects.h"
#include "posevote/io/dataset_record.h"
#include "posevote/io/model_check.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"
#include "posevote/util/files.h"
#include "posevote/util/strings.h"

namespace posevote::synth {
namespace fs = std::filesystem;
using geometry::Rigid3d;
using Rng = std::mt19937_64;

namespace {

constexpr double kPi = 3.14159265358979323846;

Rng MakeRng(std::uint64_t seed, int scene, int frame, int salt) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(scene), static_cast<std::uint32_t>(frame),
                    static_cast<std::uint32_t>(salt)};
  return Rng(seq);
}

double Uniform(Rng& rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }

cv::Vec3d RandomColor(Rng& rng) {
  // Saturated colours from a random hue (HSV → RGB by hand, deterministic).
  const double h = Uniform(rng, 0, 6), s = Uniform(rng, 0.45, 0.95), v = Uniform(rng, 140, 250);
  const double c = v * s, x = c * (1 - std::abs(std::fmod(h, 2.0) - 1)), m = v - c;
  const int sector = static_cast<int>(h) % 6;
  const double table[6][3] = {{c, x, 0}, {x, c, 0}, {0, c, x}, {0, x, c}, {x, 0, c}, {c, 0, x}};
  return {table[sector][0] + m, table[sector][1] + m, table[sector][2] + m};
}

// Value noise in [0, 1]: octaves of random grids upsampled bicubically.
cv::Mat ValueNoise(Rng& rng, int size, int base_cells, int octaves) {
  cv::Mat sum(size, size, CV_32FC1, cv::Scalar(0));
  double amplitude = 1, total = 0;
  for (int o = 0, cells = base_cells; o < octaves; ++o, cells *= 2, amplitude *= 0.5) {
    cv::Mat grid(cells + 1, cells + 1, CV_32FC1);
    for (int r = 0; r <= cells; ++r) {
      for (int c = 0; c <= cells; ++c) grid.at<float>(r, c) = static_cast<float>(Uniform(rng, 0, 1));
    }
    cv::Mat up;
    cv::resize(grid, up, cv::Size(size, size), 0, 0, cv::INTER_CUBIC);
    sum += up * amplitude;
    total += amplitude;
  }
  sum /= total;
  return sum;
}

// A procedural RGB texture: kind 0 wood-like rings, 1 checker with noise, 2 marble-like noise,
// 3 stripes; two random colours.
cv::Mat ProceduralTexture(Rng& rng, int size, int kind) {
  const cv::Vec3d a = RandomColor(rng), b = RandomColor(rng) * Uniform(rng, 0.4, 0.9);
  const cv::Mat noise = ValueNoise(rng, size, 4, 4);
  const double frequency = Uniform(rng, 3, 12);
  const int checks = 2 * static_cast<int>(Uniform(rng, 2, 8));
  cv::Mat texture(size, size, CV_8UC3);
  for (int r = 0; r < size; ++r) {
    for (int c = 0; c < size; ++c) {
      const double x = static_cast<double>(c) / size, y = static_cast<double>(r) / size, n = noise.at<float>(r, c);
      double t = 0;
      switch (kind % 4) {
        case 0: t = 0.5 + 0.5 * std::sin(2 * kPi * (frequency * y + 2.5 * n)); break;
        case 1: t = (((c * checks / size) + (r * checks / size)) % 2) * 0.8 + 0.2 * n; break;
        case 2: t = 0.5 + 0.5 * std::sin(2 * kPi * (frequency * 0.5 * (x + y) + 4 * n)); break;
        default: t = std::fmod(frequency * x + 0.3 * n, 1.0) < 0.5 ? 0.15 * n : 0.85 + 0.15 * n; break;
      }
      const cv::Vec3d color = a * t + b * (1 - t);
      texture.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uchar>(color[0]), cv::saturate_cast<uchar>(color[1]),
                                              cv::saturate_cast<uchar>(color[2]));
    }
  }
  return texture;
}

template <typename ColorOf>
SyntheticModel MakeModel(int id, std::string name, const geometry::TriangleMesh& mesh, const ColorOf& color_of) {
  SyntheticModel model;
  model.obj_id = id;
  model.name = std::move(name);
  model.mesh.vertices = mesh.vertices;
  model.mesh.faces = mesh.faces;
  model.mesh.num_source_faces = static_cast<int>(mesh.faces.rows());
  model.mesh.normals = geometry::VertexNormals(mesh);
  model.mesh.colors.resize(mesh.vertices.rows(), 3);
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    const Eigen::Vector3d c = color_of(Eigen::Vector3d(mesh.vertices.row(v).cast<double>().transpose()));
    for (int ch = 0; ch < 3; ++ch) model.mesh.colors(v, ch) = cv::saturate_cast<uchar>(c[ch]);
  }
  return model;
}

Rigid3d RotationAbout(const Eigen::Vector3d& axis, double angle) {
  Rigid3d r;
  r.rotation = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  return r;
}

// A textured quad (two triangles) with corners p0..p3 and texture repeats per metre.
struct Surface {
  geometry::TriangleMesh mesh;
  render::MeshAppearance look;
};
Surface Quad(const std::array<Eigen::Vector3d, 4>& corners, double repeats_per_m, const cv::Mat& texture) {
  Surface s;
  s.mesh.vertices.resize(4, 3);
  s.look.texcoords.resize(4, 2);
  const Eigen::Vector3d e1 = corners[1] - corners[0], e2 = corners[3] - corners[0];
  for (int i = 0; i < 4; ++i) {
    s.mesh.vertices.row(i) = corners[static_cast<std::size_t>(i)].cast<float>().transpose();
    const Eigen::Vector3d d = corners[static_cast<std::size_t>(i)] - corners[0];
    s.look.texcoords(i, 0) = static_cast<float>(d.dot(e1.normalized()) * repeats_per_m);
    s.look.texcoords(i, 1) = static_cast<float>(d.dot(e2.normalized()) * repeats_per_m);
  }
  s.mesh.faces.resize(2, 3);
  s.mesh.faces << 0, 1, 2, 0, 2, 3;
  s.look.texture = texture;
  return s;
}

struct Instance {
  int model = 0;  // index into the model list
  Rigid3d world_from_obj;
};

struct Scene {
  std::vector<Instance> instances;
  std::vector<Surface> background;
  Eigen::Vector3d light_world;
  double ambient = 0.4;
};

Scene ComposeScene(const std::vector<SyntheticModel>& models, const SyntheticDatasetOptions& options, int lo, int hi,
                   int scene_id) {
  Rng rng = MakeRng(options.seed, scene_id, -1, 1);
  Scene scene;
  const int n = static_cast<int>(models.size());
  const int count = std::uniform_int_distribution<int>(lo, hi)(rng);
  std::vector<int> order(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  std::shuffle(order.begin(), order.end(), rng);
  order.resize(static_cast<std::size_t>(count));
  std::sort(order.begin(), order.end());
  if (options.instances > 1) {  // each drawn object `instances` times, copies side by side in the list
    std::vector<int> copies;
    for (const int m : order) copies.insert(copies.end(), static_cast<std::size_t>(options.instances), m);
    order = std::move(copies);
  }

  // Rest each object on a bounding-box face, yaw at random, and pack the footprints.
  std::vector<std::pair<Eigen::Vector2d, double>> footprints;
  for (const int m : order) {
    const geometry::ModelInfo info = geometry::ComputeModelInfo(models[static_cast<std::size_t>(m)].mesh.vertices);
    const Eigen::Vector3d size = info.bbox_max - info.bbox_min;
    const int up_axis = std::uniform_int_distribution<int>(0, 5)(rng);
    Eigen::Vector3d up = Eigen::Vector3d::Zero();
    up[up_axis % 3] = up_axis < 3 ? 1 : -1;
    const Eigen::Matrix3d tilt = Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const Eigen::Matrix3d yaw = Eigen::AngleAxisd(Uniform(rng, 0, 2 * kPi), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const double height = size[up_axis % 3];
    double footprint = 0;
    for (int a = 0; a < 3; ++a) footprint += a == up_axis % 3 ? 0 : 0.25 * size[a] * size[a];
    footprint = std::sqrt(footprint);
    Eigen::Vector2d xy = Eigen::Vector2d::Zero();
    double radius = 0.06;
    for (int attempt = 0;; ++attempt) {
      const double angle = Uniform(rng, 0, 2 * kPi), r = radius * std::sqrt(Uniform(rng, 0, 1));
      xy = {r * std::cos(angle), r * std::sin(angle)};
      bool free = true;
      for (const auto& [other, other_radius] : footprints) free = free && (xy - other).norm() > footprint + other_radius + 0.004;
      if (free) break;
      if (attempt % 20 == 19) radius += 0.02;  // widen the area when it is crowded
    }
    footprints.emplace_back(xy, footprint);
    Instance instance;
    instance.model = m;
    instance.world_from_obj.rotation = yaw * tilt;
    // The model origin is its box centre (up to the models' own centring): lift by half the height
    // and by the centre's offset along the up direction.
    const Eigen::Vector3d centre = 0.5 * (info.bbox_min + info.bbox_max);
    instance.world_from_obj.translation =
        Eigen::Vector3d(xy.x(), xy.y(), 0.5 * height) - instance.world_from_obj.rotation * centre;
    scene.instances.push_back(instance);
  }

  // Table (1.6 × 1.2 m at z = 0), floor 0.75 m below, four walls 2.5–3.5 m away.
  const double tx = 0.8, ty = 0.6, floor_z = -0.75, wall = Uniform(rng, 2.5, 3.5), top = 2.2;
  scene.background.push_back(Quad({Eigen::Vector3d(-tx, -ty, 0), {tx, -ty, 0}, {tx, ty, 0}, {-tx, ty, 0}},
                                  Uniform(rng, 1.5, 4), ProceduralTexture(rng, 256, 0)));
  scene.background.push_back(Quad({Eigen::Vector3d(-wall, -wall, floor_z), {wall, -wall, floor_z}, {wall, wall, floor_z},
                                   {-wall, wall, floor_z}},
                                  Uniform(rng, 0.5, 2), ProceduralTexture(rng, 256, 1)));
  for (int w = 0; w < 4; ++w) {
    const Rigid3d turn = RotationAbout(Eigen::Vector3d::UnitZ(), w * kPi / 2);
    const std::array<Eigen::Vector3d, 4> corners = {turn * Eigen::Vector3d(-wall, wall, floor_z),
                                                    turn * Eigen::Vector3d(wall, wall, floor_z),
                                                    turn * Eigen::Vector3d(wall, wall, top),
                                                    turn * Eigen::Vector3d(-wall, wall, top)};
    scene.background.push_back(Quad(corners, Uniform(rng, 0.3, 1.5), ProceduralTexture(rng, 256, 2 + w % 2)));
  }
  // A table front edge panel so the table has thickness seen from low elevations.
  scene.background.push_back(Quad({Eigen::Vector3d(-tx, -ty, -0.03), {tx, -ty, -0.03}, {tx, -ty, 0}, {-tx, -ty, 0}},
                                  2, scene.background[0].look.texture));
  const double light_azimuth = Uniform(rng, 0, 2 * kPi), light_elevation = Uniform(rng, 0.6, 1.4);
  scene.light_world = Eigen::Vector3d(std::cos(light_elevation) * std::cos(light_azimuth),
                                      std::cos(light_elevation) * std::sin(light_azimuth), std::sin(light_elevation));
  scene.ambient = Uniform(rng, 0.3, 0.5);
  return scene;
}

Rigid3d CameraPose(Rng& rng, const SyntheticDatasetOptions& options) {
  const Eigen::Vector3d target(Uniform(rng, -0.04, 0.04), Uniform(rng, -0.04, 0.04), Uniform(rng, 0.0, 0.04));
  const double distance = Uniform(rng, options.min_distance_m, options.max_distance_m);
  const double elevation = Uniform(rng, options.min_elevation_deg, options.max_elevation_deg) * kPi / 180;
  const double azimuth = Uniform(rng, 0, 2 * kPi), roll = Uniform(rng, -0.15, 0.15);
  const Eigen::Vector3d position =
      target + distance * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth),
                                          std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
  const Eigen::Vector3d z = (target - position).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Rigid3d cam_from_world;
  cam_from_world.rotation.row(0) = x.transpose();
  cam_from_world.rotation.row(1) = y.transpose();
  cam_from_world.rotation.row(2) = z.transpose();
  cam_from_world.rotation = Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix() * cam_from_world.rotation;
  cam_from_world.translation = -(cam_from_world.rotation * position);
  return cam_from_world;
}

// The sensor: noise, quantisation, range and holes applied to a clean Z image (metres).
cv::Mat SimulateDepth(const cv::Mat& clean, const SyntheticDatasetOptions& options, Rng& rng) {
  cv::Mat depth = clean.clone();
  const int rows = depth.rows, cols = depth.cols;
  // Depth discontinuities: pixels next to a step of more than 2 cm, then one pixel wider.
  cv::Mat edges(rows, cols, CV_8UC1, cv::Scalar(0));
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const float z = clean.at<float>(r, c);
      const float right = c + 1 < cols ? clean.at<float>(r, c + 1) : z, down = r + 1 < rows ? clean.at<float>(r + 1, c) : z;
      if (std::abs(z - right) > 0.02f || std::abs(z - down) > 0.02f) edges.at<uchar>(r, c) = 255;
    }
  }
  cv::dilate(edges, edges, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double fb = options.disparity_focal_baseline;
  for (int r = 0; r < rows; ++r) {
    float* d = depth.ptr<float>(r);
    const uchar* e = edges.ptr<uchar>(r);
    for (int c = 0; c < cols; ++c) {
      // Draw every variate for every pixel so the stream does not depend on the image content.
      const double noise = gauss(rng), drop = unit(rng), edge_drop = unit(rng);
      double z = d[c];
      if (!(z > 0)) continue;
      const double sigma = options.noise_a_m + options.noise_b_per_m * (z - 0.4) * (z - 0.4);
      z += sigma * noise;
      if (fb > 0 && z > 0) z = fb / (std::round(fb / z * 8.0) / 8.0);
      const bool hole = z < options.min_range_m || z > options.max_range_m || drop < options.dropout_fraction ||
                        (e[c] != 0 && edge_drop < options.edge_hole_probability);
      d[c] = hole ? 0.0f : static_cast<float>(z);
    }
  }
  const double scale = cols / 640.0;
  for (int b = 0; b < options.hole_blobs; ++b) {
    const cv::Point centre(static_cast<int>(unit(rng) * cols), static_cast<int>(unit(rng) * rows));
    const cv::Size axes(std::max(1, static_cast<int>((2 + 10 * unit(rng)) * scale)),
                        std::max(1, static_cast<int>((2 + 10 * unit(rng)) * scale)));
    cv::ellipse(depth, centre, axes, unit(rng) * 180, 0, 360, cv::Scalar(0), cv::FILLED, cv::LINE_8);
  }
  return depth;
}

void SimulateColor(cv::Mat& rgb, const SyntheticDatasetOptions& options, Rng& rng) {
  cv::GaussianBlur(rgb, rgb, {3, 3}, 0.6, 0.6, cv::BORDER_REPLICATE);
  const double gain = Uniform(rng, 0.85, 1.15);
  std::normal_distribution<double> gauss(0.0, options.rgb_noise_sigma);
  for (int r = 0; r < rgb.rows; ++r) {
    auto* p = rgb.ptr<cv::Vec3b>(r);
    for (int c = 0; c < rgb.cols; ++c) {
      for (int ch = 0; ch < 3; ++ch) p[c][ch] = cv::saturate_cast<uchar>(p[c][ch] * gain + gauss(rng));
    }
  }
}

util::Status ValidateOptions(const SyntheticDatasetOptions& o) {
  if (o.num_scenes < 1) return util::InvalidArgument("synth: --scenes must be at least 1");
  if (o.frames_per_scene < 1) return util::InvalidArgument("synth: --frames must be at least 1");
  if (o.width < 16 || o.height < 16) return util::InvalidArgument("synth: --width and --height must be at least 16");
  // Defaults are resolved against the number of objects (ChooseObjects); values given must agree.
  if (o.min_objects < 1 || o.max_objects < 1 ||
      (o.min_objects_given && o.max_objects_given && o.max_objects < o.min_objects)) {
    return util::InvalidArgument("synth: objects per scene must satisfy 1 ≤ --min-objects ≤ --max-objects");
  }
  if (!(o.min_distance_m > 0.1) || o.max_distance_m < o.min_distance_m) {
    return util::InvalidArgument("synth: camera distances must satisfy 0.1 < min ≤ max");
  }
  if (!(o.depth_scale > 0)) return util::InvalidArgument("synth: depth_scale must be positive");
  if (!(o.models_scale > 0)) return util::InvalidArgument("synth: models_scale must be positive");
  if (o.num_threads < 1) return util::InvalidArgument("synth: --threads must be at least 1");
  if (o.instances < 1) return util::InvalidArgument("synth: --instances must be at least 1");
  return util::Status::Ok();
}

// The --models files (ids: SyntheticDatasetOptions::builtin), each through the model check.
util::Status LoadExtraModels(const SyntheticDatasetOptions& options, std::vector<SyntheticModel>& models) {
  if (options.models_dir.empty()) return util::Status::Ok();
  std::error_code ec;
  if (!fs::is_directory(options.models_dir, ec)) {
    return util::NotFound(options.models_dir.string() + ": --models folder not found");
  }
  std::vector<fs::path> files, others;
  for (const auto& entry : fs::directory_iterator(options.models_dir)) {
    (entry.path().extension() == ".ply" ? files : others).push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  std::sort(others.begin(), others.end());
  if (files.empty()) {
    return util::NotFound(options.models_dir.string() + ": the --models folder has no *.ply file" +
                          (others.empty() ? std::string(" (it is empty)")
                                          : " (" + std::to_string(others.size()) + " other file(s), e.g. " +
                                                others.front().filename().string() + ")"));
  }
  // Every file read and checked first (a bad file is the data's error), then the ids.
  std::vector<std::string> textures;
  std::vector<SyntheticModel> loaded;
  for (const fs::path& file : files) {
    io::ModelCheckOptions check;
    check.scale = options.models_scale;
    check.scale_given = options.models_scale_given;
    check.center = options.models_center;
    util::Result<io::CheckedModel> checked = io::ReadCheckedModel(file, check);
    if (!checked.ok()) return checked.status();
    PV_RETURN_IF_ERROR(checked->report.status());
    if (options.warning) {
      for (const std::string& warning : checked->report.warnings) options.warning(file.string() + ": " + warning);
    }
    SyntheticModel model;
    model.name = file.stem().string();
    model.source = fs::absolute(file, ec).lexically_normal().string();
    model.scale = checked->report.scale;
    model.centred = checked->report.centred;
    model.mesh = std::move(checked->mesh);
    util::Result<cv::Mat> texture = io::ReadModelTexture(file, model.mesh);
    if (!texture.ok()) return texture.status();
    model.texture = std::move(texture).value();
    if (!model.mesh.texture_file.empty()) textures.push_back(model.mesh.texture_file);
    loaded.push_back(std::move(model));
  }
  // Ids: obj_NNNNNN.ply keeps N; the other files take the smallest free ids from 7 up.
  std::map<int, std::string> taken;
  for (const SyntheticModel& model : models) taken[model.obj_id] = "the built-in '" + model.name + "'";
  for (std::size_t f = 0; f < files.size(); ++f) {
    const int id = io::ObjIdFromModelFileName(files[f]);
    if (id < 0) continue;
    if (id == 0 || taken.count(id) > 0) {
      return util::InvalidArgument(files[f].string() + ": object id " + std::to_string(id) + " (from the file name) " +
                                   (id == 0 ? std::string("is not a BOP object id (they start at 1)")
                                            : "is also " + taken[id] + (id <= 6 ? " (--no-builtin leaves the built-ins out)" : "")) +
                                   "; rename the file");
    }
    taken[id] = files[f].string();
    loaded[f].obj_id = id;
  }
  int next = 7;
  for (std::size_t f = 0; f < files.size(); ++f) {
    if (loaded[f].obj_id > 0) continue;
    while (taken.count(next) > 0) ++next;
    loaded[f].obj_id = next;
    taken[next] = files[f].string();
  }
  // A dataset's models/ folder (`dataset add-object` wrote it): its posevote_objects.json names
  // the files the obj_NNNNNN.ply came from.
  fs::path models_dir = options.models_dir.lexically_normal();
  if (models_dir.filename().empty()) models_dir = models_dir.parent_path();  // "DIR/models/"
  const fs::path dataset_root = models_dir.parent_path();
  if (models_dir.filename() == "models" && fs::exists(dataset_root / io::kDatasetObjectsFile, ec)) {
    util::Result<std::vector<io::DatasetObject>> known = io::ReadDatasetObjects(dataset_root);
    if (!known.ok()) return known.status();
    for (std::size_t f = 0; f < files.size(); ++f) {
      if (io::ObjIdFromModelFileName(files[f]) < 0) continue;
      for (const io::DatasetObject& o : *known) {
        if (o.obj_id != loaded[f].obj_id) continue;
        loaded[f].name = o.name;
        loaded[f].source = o.source;
        loaded[f].scale = o.scale;
        loaded[f].centred = o.centred || loaded[f].centred;
      }
    }
  }
  for (SyntheticModel& model : loaded) models.push_back(std::move(model));
  if (options.warning) {
    for (const fs::path& other : others) {
      // A BOP models folder's own files (what `dataset add-object` writes beside the meshes) are expected.
      const std::string name = other.filename().string();
      if (name == "models_info.json" || util::EndsWith(name, "_keypoints.json")) continue;
      if (std::find(textures.begin(), textures.end(), name) == textures.end()) {
        options.warning(other.string() + ": not a .ply file and no model's texture: skipped");
      }
    }
  }
  std::sort(models.begin(), models.end(),
            [](const SyntheticModel& a, const SyntheticModel& b) { return a.obj_id < b.obj_id; });
  return util::Status::Ok();
}

// How many objects a scene has: [lo, hi].
struct ObjectsPerScene {
  int lo = 0, hi = 0;
};

// The objects the scenes are drawn from (`objects`, else all), and how many per scene
// (SyntheticDatasetOptions::min_objects).
util::Result<ObjectsPerScene> ChooseObjects(const SyntheticDatasetOptions& options, std::vector<SyntheticModel>& models) {
  if (!options.objects.empty()) {
    std::vector<SyntheticModel> chosen;
    for (const int id : options.objects) {
      const auto found = std::find_if(models.begin(), models.end(), [id](const SyntheticModel& m) { return m.obj_id == id; });
      if (found == models.end()) {
        std::string known;
        for (const SyntheticModel& m : models) known += (known.empty() ? "" : ", ") + std::to_string(m.obj_id) + " " + m.name;
        return util::InvalidArgument("synth: --objects " + std::to_string(id) + ": no such object (there are " +
                                     (known.empty() ? std::string("none") : known) + ")");
      }
      for (const SyntheticModel& m : chosen) {
        if (m.obj_id == id) return util::InvalidArgument("synth: --objects lists " + std::to_string(id) + " twice");
      }
      chosen.push_back(*found);
    }
    std::sort(chosen.begin(), chosen.end(),
              [](const SyntheticModel& a, const SyntheticModel& b) { return a.obj_id < b.obj_id; });
    models = std::move(chosen);
  }
  const int n = static_cast<int>(models.size());
  if (n == 0) return util::InvalidArgument("synth: no objects (--no-builtin without --models)");
  ObjectsPerScene count;
  if (options.max_objects_given) {
    count.hi = std::min(options.max_objects, n);
    if (options.max_objects > n && options.warning) {
      options.warning("synth: --max-objects " + std::to_string(options.max_objects) + " is more than the " +
                      std::to_string(n) + " object(s) there are: at most " + std::to_string(n) + " per scene");
    }
  } else if (!options.objects.empty()) {
    count.hi = n;
  } else {
    count.hi = std::min(options.min_objects_given ? std::max(options.max_objects, options.min_objects) : options.max_objects, n);
  }
  if (options.min_objects_given) {
    if (options.min_objects > n) {
      return util::InvalidArgument("synth: --min-objects " + std::to_string(options.min_objects) + " is more than the " +
                                   std::to_string(n) + " object(s) there are to choose from");
    }
    count.lo = options.min_objects;  // ≤ hi: ValidateOptions compared it with a max given, hi is at least it otherwise
  } else {
    count.lo = !options.objects.empty() && !options.max_objects_given ? count.hi : std::min(options.min_objects, count.hi);
  }
  return count;
}

constexpr const char* kLockFile = io::kDatasetLockFile;
constexpr const char* kGenerator = "posevote synth";

// The options the files depend on, as the dataset record keeps them (exact decimal text).
std::map<std::string, std::string> RecordArguments(const SyntheticDatasetOptions& o) {
  const auto number = [](double value) {  // the shortest text that reads back as `value`
    char text[64];
    const std::to_chars_result end = std::to_chars(text, text + sizeof(text), value);
    return std::string(text, end.ptr);
  };
  std::error_code ec;
  const fs::path models = o.models_dir.empty() ? fs::path() : fs::absolute(o.models_dir, ec).lexically_normal();
  std::map<std::string, std::string> arguments = {{"scenes", std::to_string(o.num_scenes)},
          {"frames", std::to_string(o.frames_per_scene)},
          {"seed", std::to_string(o.seed)},
          {"width", std::to_string(o.width)},
          {"height", std::to_string(o.height)},
          {"models", models.string()},
          {"models_scale", number(o.models_scale)},
          {"min_objects", std::to_string(o.min_objects)},
          {"max_objects", std::to_string(o.max_objects)},
          {"min_distance_m", number(o.min_distance_m)},
          {"max_distance_m", number(o.max_distance_m)},
          {"min_elevation_deg", number(o.min_elevation_deg)},
          {"max_elevation_deg", number(o.max_elevation_deg)},
          {"noise_a_m", number(o.noise_a_m)},
          {"noise_b_per_m", number(o.noise_b_per_m)},
          {"disparity_focal_baseline", number(o.disparity_focal_baseline)},
          {"min_range_m", number(o.min_range_m)},
          {"max_range_m", number(o.max_range_m)},
          {"dropout_fraction", number(o.dropout_fraction)},
          {"hole_blobs", std::to_string(o.hole_blobs)},
          {"edge_hole_probability", number(o.edge_hole_probability)},
          {"depth_scale", number(o.depth_scale)},
          {"rgb_noise_sigma", number(o.rgb_noise_sigma)}};
  // Arguments added later are recorded only when not at their default, so that a record written
  // before they existed still resumes.
  if (o.models_center) arguments["models_center"] = "true";
  if (!o.builtin) arguments["builtin"] = "false";
  if (o.instances != 1) arguments["instances"] = std::to_string(o.instances);
  if (!o.objects.empty()) {
    std::string ids;
    for (const int id : o.objects) ids += (ids.empty() ? "" : ",") + std::to_string(id);
    arguments["objects"] = ids;
  }
  return arguments;
}

// The first argument whose value differs ("seed was '11', now '12'"), or "".
std::string FirstDifference(const std::map<std::string, std::string>& was, const std::map<std::string, std::string>& now) {
  std::map<std::string, std::string> names = was;
  names.insert(now.begin(), now.end());
  for (const auto& [name, unused] : names) {
    const auto a = was.find(name), b = now.find(name);
    const std::string before = a == was.end() ? "(none)" : "'" + a->second + "'";
    const std::string after = b == now.end() ? "(none)" : "'" + b->second + "'";
    if (before != after) return name + " was " + before + ", now " + after;
  }
  return "";
}

// Makes the locked folder ready for `record`'s run (SyntheticOutputMode) and returns the first
// scene to write: 0, or the scenes an earlier run finished (kResume).
util::Result<int> PrepareOutput(const fs::path& root, SyntheticOutputMode mode, const io::DatasetRecord& record) {
  std::vector<std::string> entries;
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (name != kLockFile) entries.push_back(name);
  }
  if (ec) return util::IoError(root.string() + ": cannot list the output folder: " + ec.message());
  if (entries.empty()) return 0;
  std::sort(entries.begin(), entries.end());
  const fs::path record_path = root / io::kDatasetRecordFile;
  switch (mode) {
    case SyntheticOutputMode::kNew: {
      std::vector<std::string> shown(entries.begin(), entries.begin() + std::min<std::size_t>(entries.size(), 4));
      std::string list;
      for (const std::string& name : shown) list += (list.empty() ? "" : ", ") + name;
      if (shown.size() < entries.size()) list += ", ...";
      return util::Status(util::StatusCode::kAlreadyExists,
                          root.string() + ": the output folder is not empty (" + std::to_string(entries.size()) +
                              " entries: " + list + "); pass --overwrite to replace the dataset synth writes there, "
                              "or --resume to finish an interrupted synth run with the same arguments");
    }
    case SyntheticOutputMode::kOverwrite: {
      // The record first: from here on the folder says that it is incomplete.
      PV_RETURN_IF_ERROR(io::WriteDatasetRecord(root, record));
      for (const char* name :
           {"camera.json", "test_targets_bop19.json", "models", "models_eval", io::kDatasetObjectsFile, "test"}) {
        fs::remove_all(root / name, ec);
        if (ec) return util::IoError((root / name).string() + ": cannot remove (--overwrite): " + ec.message());
      }
      return 0;
    }
    case SyntheticOutputMode::kResume: {
      util::Result<std::optional<io::DatasetRecord>> earlier = io::ReadDatasetRecord(root);
      if (!earlier.ok()) return earlier.status();
      if (!earlier->has_value()) {
        return util::Status(util::StatusCode::kAlreadyExists,
                            root.string() + ": --resume: the folder is not empty but has no " +
                                io::kDatasetRecordFile + ", so there is no synth run to resume "
                                "(--overwrite replaces what synth writes there)");
      }
      const io::DatasetRecord& was = **earlier;
      std::string difference = was.generator == record.generator
                                   ? FirstDifference(was.arguments, record.arguments)
                                   : "generator was '" + was.generator + "', now '" + record.generator + "'";
      if (!difference.empty()) {
        return util::InvalidArgument(record_path.string() + ": --resume with other arguments: " + difference +
                                     " (resume continues the same run; --overwrite starts a new one)");
      }
      return was.complete ? was.scenes_total : was.scenes_done;
    }
  }
  return util::Internal("PrepareOutput: unknown mode");
}

}  // namespace

std::vector<SyntheticModel> BuiltInSyntheticModels() {
  constexpr double kEdge = 0.006;
  std::vector<SyntheticModel> models;
  // 1: L block, diagonal stripes.
  models.push_back(MakeModel(1, "l_block", MakeLBlock(0.12, 0.08, 0.04, 0.05, kEdge),
                             [](const Eigen::Vector3d& p) {
                               const bool stripe = std::fmod(std::abs(p.x() + p.y() + 1.0) * 50, 1.0) < 0.5;
                               return stripe ? Eigen::Vector3d(230, 120, 30) : Eigen::Vector3d(40, 60, 160);
                             }));
  // 2: can, rings along z (not mirror symmetric in z).
  models.push_back(MakeModel(2, "can", MakeCylinder(0.035, 0.11, 32, kEdge), [](const Eigen::Vector3d& p) {
    const double t = (p.z() + 0.055) / 0.11;
    return t < 0.25 ? Eigen::Vector3d(200, 30, 30) : t < 0.8 ? Eigen::Vector3d(235, 235, 225) : Eigen::Vector3d(60, 60, 70);
  }));
  SyntheticModel& can = models.back();
  can.symmetries_continuous.push_back({Eigen::Vector3d::UnitZ(), Eigen::Vector3d::Zero()});
  // 3: box with a handle, checker.
  models.push_back(MakeModel(3, "handle_box", MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025, kEdge),
                             [](const Eigen::Vector3d& p) {
                               const int cell = static_cast<int>(std::floor(p.x() / 0.015) + std::floor(p.y() / 0.015) +
                                                                 std::floor(p.z() / 0.015));
                               return (cell & 1) ? Eigen::Vector3d(30, 150, 60) : Eigen::Vector3d(240, 220, 60);
                             }));
  // 4: box, colour by |x|, |y|, |z|: invariant under the three 180° turns.
  models.push_back(MakeModel(4, "box", MakeBox(0.10, 0.07, 0.035, kEdge), [](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(80 + 3000 * std::abs(p.x()), 60 + 4000 * std::abs(p.y()), 120 + 6000 * std::abs(p.z()));
  }));
  for (int axis = 0; axis < 3; ++axis) {
    models.back().symmetries_discrete.push_back(RotationAbout(Eigen::Matrix3d::Identity().col(axis), kPi));
  }
  // 5: hexagonal prism, colour by |z| and the distance from the axis: the dihedral group D6.
  models.push_back(MakeModel(5, "hex_prism", MakeCylinder(0.04, 0.07, 6, kEdge), [](const Eigen::Vector3d& p) {
    const double r = std::hypot(p.x(), p.y());
    return std::abs(p.z()) > 0.03 ? Eigen::Vector3d(150, 40, 170) : Eigen::Vector3d(90 + 3000 * r, 200, 210 - 2000 * r);
  }));
  for (int k = 0; k < 6; ++k) {
    const Rigid3d turn = RotationAbout(Eigen::Vector3d::UnitZ(), k * kPi / 3);
    if (k > 0) models.back().symmetries_discrete.push_back(turn);
    models.back().symmetries_discrete.push_back(turn * RotationAbout(Eigen::Vector3d::UnitX(), kPi));
  }
  // 6: cylinder with one coloured band along its side: no symmetry.
  models.push_back(MakeModel(6, "striped_can", MakeCylinder(0.03, 0.09, 32, kEdge),
                             [](const Eigen::Vector3d& p) {
                               const double angle = std::atan2(p.y(), p.x());
                               if (std::abs(angle) < 0.6 && p.z() > -0.02) return Eigen::Vector3d(20, 20, 200);
                               return p.z() > 0.035 ? Eigen::Vector3d(250, 250, 250) : Eigen::Vector3d(200, 170, 120);
                             }));
  return models;
}

util::Result<SyntheticDatasetSummary> GenerateSyntheticDataset(const fs::path& root,
                                                               const SyntheticDatasetOptions& options,
                                                               const std::function<void(const SyntheticProgress&)>& progress) {
  PV_RETURN_IF_ERROR(ValidateOptions(options));
  const auto start = std::chrono::steady_clock::now();
  std::vector<SyntheticModel> models = options.builtin ? BuiltInSyntheticModels() : std::vector<SyntheticModel>();
  PV_RETURN_IF_ERROR(LoadExtraModels(options, models));
  util::Result<ObjectsPerScene> per_scene = ChooseObjects(options, models);
  if (!per_scene.ok()) return per_scene.status();

  // The folder: locked for the whole run, prepared for the mode, marked incomplete.
  std::error_code ec;
  fs::create_directories(root, ec);
  if (ec) return util::IoError(root.string() + ": cannot create folder: " + ec.message());
  util::Result<util::FileLock> lock = util::FileLock::Acquire(root / kLockFile);
  if (!lock.ok()) {
    if (lock.status().code() != util::StatusCode::kFailedPrecondition) return lock.status();
    return util::FailedPrecondition(root.string() + ": another writer is writing this dataset (" +
                                    lock.status().message() + "); wait for it to finish, or choose another --out");
  }
  io::DatasetRecord record;
  record.generator = kGenerator;
  record.posevote_version = POSEVOTE_VERSION;
  record.arguments = RecordArguments(options);
  record.scenes_total = options.num_scenes;
  util::Result<int> first_scene = PrepareOutput(root, options.output, record);
  if (!first_scene.ok()) return first_scene.status();
  record.scenes_done = *first_scene;
  PV_RETURN_IF_ERROR(io::WriteDatasetRecord(root, record));

  // Dataset-level files.
  io::BopCamera camera;
  geometry::CameraIntrinsics& k = camera.intrinsics;
  k = {1066.778 * options.width / 640.0, 1067.487 * options.height / 480.0, 312.9869 * options.width / 640.0,
       241.3109 * options.height / 480.0, options.width, options.height};
  camera.depth_scale = options.depth_scale;
  fs::create_directories(root / "models", ec);
  if (ec) return util::IoError((root / "models").string() + ": cannot create folder: " + ec.message());
  PV_RETURN_IF_ERROR(io::WriteBopCamera(root / "camera.json", camera));
  std::map<int, io::BopModelInfo> infos;
  std::vector<io::DatasetObject> objects;
  for (const SyntheticModel& model : models) {
    PV_RETURN_IF_ERROR(io::WriteDatasetObjectFiles(root, model.obj_id, model.mesh, model.texture, 8, true));
    io::BopModelInfo info = io::ComputeBopModelInfo(model.obj_id, model.mesh.vertices);
    info.symmetries_discrete = model.symmetries_discrete;
    info.symmetries_continuous = model.symmetries_continuous;
    info.posevote_source = model.source == "built-in" ? "built-in " + model.name : model.source;
    infos[model.obj_id] = info;
    objects.push_back({model.obj_id, model.name, model.source, model.scale, model.centred});
  }
  PV_RETURN_IF_ERROR(io::WriteDatasetObjectInfos(root, infos, true));
  PV_RETURN_IF_ERROR(io::WriteDatasetObjects(root, objects));

  SyntheticDatasetSummary summary;
  summary.num_objects = static_cast<int>(models.size());
  std::vector<io::BopImageInfo> all_images;
  // Scenes an earlier run finished (kResume): their annotations, read back, go into the targets.
  for (int scene_id = 0; scene_id < *first_scene; ++scene_id) {
    util::Result<std::vector<io::BopImageInfo>> kept =
        io::ReadBopScene(root / "test" / io::BopId(scene_id), scene_id, camera, infos);
    if (!kept.ok()) return kept.status();
    all_images.insert(all_images.end(), kept->begin(), kept->end());
  }
  summary.scenes_kept = *first_scene;
  for (int scene_id = *first_scene; scene_id < options.num_scenes; ++scene_id) {
    const Scene scene = ComposeScene(models, options, per_scene->lo, per_scene->hi, scene_id);
    util::Result<io::BopSceneWriter> writer = io::BopSceneWriter::Create(root, "test", scene_id);
    if (!writer.ok()) return writer.status();
    for (int im_id = 0; im_id < options.frames_per_scene; ++im_id) {
      Rng rng = MakeRng(options.seed, scene_id, im_id, 2);
      const Rigid3d cam_from_world = CameraPose(rng, options);
      render::RasterizerOptions ropts;
      ropts.num_threads = options.num_threads;
      ropts.ambient = scene.ambient;
      ropts.light_direction = cam_from_world.rotation * scene.light_world;
      util::Result<render::Rasterizer> raster = render::Rasterizer::Create(k, ropts);
      if (!raster.ok()) return raster.status();
      for (const Surface& s : scene.background) PV_RETURN_IF_ERROR(raster->Draw(s.mesh, cam_from_world, 0, s.look));
      std::vector<render::MeshAppearance> looks;
      std::vector<geometry::TriangleMesh> meshes;
      for (std::size_t g = 0; g < scene.instances.size(); ++g) {
        const SyntheticModel& model = models[static_cast<std::size_t>(scene.instances[g].model)];
        geometry::TriangleMesh mesh{model.mesh.vertices, model.mesh.faces};
        render::MeshAppearance look;
        look.base_rgb = cv::Vec3b(180, 180, 180);
        look.vertex_colors = model.mesh.colors;
        look.texcoords = model.mesh.texcoords;
        look.texture = model.texture;
        PV_RETURN_IF_ERROR(raster->Draw(mesh, cam_from_world * scene.instances[g].world_from_obj,
                                        static_cast<int>(g) + 1, look));
        meshes.push_back(std::move(mesh));
        looks.push_back(std::move(look));
      }
      const cv::Mat depth_m = SimulateDepth(raster->depth(), options, rng);
      const cv::Mat depth_png = io::DepthToBopPng(depth_m, options.depth_scale);
      cv::Mat depth_read;  // what a reader gets back from the PNG
      depth_png.convertTo(depth_read, CV_32F, options.depth_scale / 1000.0);
      cv::Mat rgb = raster->rgb().clone();
      SimulateColor(rgb, options, rng);

      io::BopImageInfo info;
      info.scene_id = scene_id;
      info.im_id = im_id;
      info.camera = k;
      info.depth_scale = options.depth_scale;
      info.cam_from_world = cam_from_world;
      io::BopImageData data;
      data.rgb = rgb;
      data.depth = depth_png;
      for (std::size_t g = 0; g < scene.instances.size(); ++g) {
        const Rigid3d cam_from_obj = cam_from_world * scene.instances[g].world_from_obj;
        // The object alone on a canvas covering both the image and its projection.
        const Points3d in_cam = cam_from_obj.Apply(meshes[g].vertices.cast<double>());
        double u_min = 0, v_min = 0, u_max = k.width, v_max = k.height;
        for (Eigen::Index i = 0; i < in_cam.rows(); ++i) {
          if (in_cam(i, 2) <= ropts.near_m) continue;
          const double u = k.fx * in_cam(i, 0) / in_cam(i, 2) + k.cx, v = k.fy * in_cam(i, 1) / in_cam(i, 2) + k.cy;
          u_min = std::min(u_min, u), u_max = std::max(u_max, u), v_min = std::min(v_min, v), v_max = std::max(v_max, v);
        }
        // At most one image size on each side (bop_toolkit renders on a 3× canvas).
        const int left = static_cast<int>(std::min<double>(k.width, std::ceil(-u_min) + 1));
        const int topm = static_cast<int>(std::min<double>(k.height, std::ceil(-v_min) + 1));
        const int right = static_cast<int>(std::min<double>(k.width, std::ceil(u_max - k.width) + 1));
        const int bottom = static_cast<int>(std::min<double>(k.height, std::ceil(v_max - k.height) + 1));
        geometry::CameraIntrinsics canvas_k = k;
        canvas_k.cx += left;
        canvas_k.cy += topm;
        canvas_k.width = k.width + left + right;
        canvas_k.height = k.height + topm + bottom;
        util::Result<render::Rasterizer> alone = render::Rasterizer::Create(canvas_k, ropts);
        if (!alone.ok()) return alone.status();
        PV_RETURN_IF_ERROR(alone->Draw(meshes[g], cam_from_obj, 1, cv::Vec3b(255, 255, 255)));
        const cv::Mat silhouette = alone->depth() > 0;
        const cv::Mat gt_depth = alone->depth()(cv::Rect(left, topm, k.width, k.height));
        const cv::Mat visible = io::EstimateVisibleMaskBop19(depth_read, gt_depth, k, 0.015);
        io::BopGroundTruth gt;
        gt.obj_id = models[static_cast<std::size_t>(scene.instances[g].model)].obj_id;
        gt.cam_from_obj = cam_from_obj;
        gt.info = io::ComputeBopGtInfo(silhouette, {left, topm}, visible, depth_png);
        data.masks.push_back(gt_depth > 0);
        data.masks_visib.push_back(visible);
        const std::array<int, 4>& box = gt.info->bbox_obj;
        const bool inside = box[0] >= 0 && box[1] >= 0 && box[0] + box[2] < k.width && box[1] + box[3] < k.height;
        summary.num_occluded += inside && gt.info->visib_fract < 0.95 ? 1 : 0;
        ++summary.num_instances;
        info.ground_truth.push_back(gt);
      }
      PV_RETURN_IF_ERROR(writer->AddImage(info, data));
      info.has_ground_truth = true;
      all_images.push_back(info);
      ++summary.num_frames;
    }
    PV_RETURN_IF_ERROR(writer->Finish());
    record.scenes_done = scene_id + 1;
    PV_RETURN_IF_ERROR(io::WriteDatasetRecord(root, record));
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (progress) progress({scene_id + 1, options.num_scenes, summary.num_frames, summary.seconds});
  }
  PV_RETURN_IF_ERROR(io::WriteBopTargets(root / "test_targets_bop19.json", io::ComputeBopTargets(all_images)));
  record.complete = true;  // last: the dataset is complete once this is in place
  PV_RETURN_IF_ERROR(io::WriteDatasetRecord(root, record));
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace posevote::synth
