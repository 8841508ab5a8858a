// Sanity of an object model that a user brings (a PLY another tool wrote): the one check that
// every command reading a user's mesh runs (`posevote model check`, `keypoints`, `synth --models`,
// `dataset add-object`), and the one every command reading a dataset's models runs
// (ReadDatasetModel: `eval`, `run`, `vote-bench --dataset`; docs/datasets.md).
//
//   units    the file has no units. The positions are multiplied by `scale` (metres per file
//            unit; 0.001 by default: BOP models are in millimetres). A model whose diameter is
//            then under `min_diameter_m` (5 mm) or over `max_diameter_m` (5 m) is refused,
//            unless the user gave the scale (`scale_given`): the refusal names the diameter
//            found, the units the extent suggests and the fix (`--scale 1` for metres, ...).
//   origin   BOP models are centred on their bounding-box centre. An origin farther than
//            `off_centre_fraction` × diameter from that centre is reported with its offset;
//            `center` moves the origin there (vertices − centre), which only a command that
//            writes the model may do: in a dataset the poses refer to the file's origin.
//   normals  stored normals that are not unit length are renormalised; zero or non-finite
//            ones are recomputed from the faces (area-weighted, geometry::VertexNormals); a
//            file without normals gets computed ones. Each case is counted, and so are the
//            normals that stay zero (a vertex in no face, or whose faces cancel: a face that a
//            scan repeats with the opposite winding).
//   faces    degenerate faces (a repeated vertex index, or zero area to float precision:
//            |(b − a) × (c − a)| ≤ 1e-12 · diameter²) are dropped and counted. Faces wound
//            inwards (a negative signed volume) and vertices that no face uses are reported.
//
// Units and frames: the returned mesh is in metres (file units × scale), in the file's frame
// or, with `center`, translated so that the bounding-box centre is the origin.
// Thread-safety: pure functions; different models may be checked concurrently.
// Complexity: O(V²) for the exact diameter (geometry::Diameter), O(V + F) for the rest.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/io/bop.h"
#include "posevote/io/ply.h"
#include "posevote/util/status.h"

namespace posevote::io {

struct ModelCheckOptions {
  double scale = 0.001;      // metres per file unit; finite and > 0
  bool scale_given = false;  // the user said what the units are: the extent refuses nothing
  bool center = false;       // move the origin to the bounding-box centre
  double min_diameter_m = 0.005, max_diameter_m = 5.0;
  double off_centre_fraction = 0.05;  // of the diameter
  // > 0: the model is object `dataset_obj_id` of a BOP dataset (ReadDatasetModel). Nothing may
  // be rescaled or moved there (the poses refer to the file as it is), so the fixes the messages
  // name are the dataset's (`posevote dataset add-object ... --replace`), not --scale or --center.
  int dataset_obj_id = 0;
  // > 0: the diameter the dataset's models_info.json gives (m). A model whose extent is outside
  // [min, max] but whose diameter agrees with it (within `diameter_agreement`) is kept with a
  // warning: the dataset says that is the object's size.
  double dataset_diameter_m = 0;
  double diameter_agreement = 0.1;  // relative
};

// What CheckModel found and did. Lengths in metres.
struct ModelReport {
  std::string file;
  double scale = 0;
  bool scale_given = false;
  int num_vertices = 0;
  int num_source_faces = 0;     // faces in the file, before the triangle-fan split
  int num_faces = 0;            // triangles kept
  int degenerate_faces = 0;     // triangles dropped
  int unused_vertices = 0;      // vertices that no kept face uses (kept)
  double diameter_m = 0;        // largest vertex-to-vertex distance
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();   // bounding box of the returned mesh
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d center_offset_m = Eigen::Vector3d::Zero();  // box centre in the file's frame
  bool off_centre = false;      // |center_offset_m| > off_centre_fraction · diameter
  bool centred = false;         // `center` moved the origin to the box centre
  bool normals_in_file = false;
  int normals_renormalised = 0;  // stored, finite, non-zero, not unit length
  int normals_recomputed = 0;    // stored but zero or non-finite, or none in the file (all V)
  int normals_zero = 0;          // left zero: the vertex is in no face, or its faces cancel
  double signed_volume_m3 = 0;   // < 0: faces wound inwards
  std::string units;             // what the extent suggests: "millimetres", "centimetres", "metres" or ""
  std::vector<std::string> warnings;  // one line each, without the file name
  std::string refusal;                // why the model is refused ("" when it is usable)

  bool ok() const { return refusal.empty(); }
  // OK, or kFailedPrecondition "FILE: REFUSAL".
  util::Status status() const;
};

// Checks (and repairs) `mesh` in place, positions already × options.scale. `file` names the
// model in the report. PV_CHECKs a scale that is not finite and > 0 (ReadCheckedModel checks it).
ModelReport CheckModel(MeshData& mesh, const ModelCheckOptions& options, const std::string& file);

struct CheckedModel {
  MeshData mesh;  // metres, repaired as the report says
  ModelReport report;
};

// ReadPly (positions × options.scale, faces required), then CheckModel. Errors: those of ReadPly
// and kInvalidArgument for a scale that is not finite and > 0. A refused model is not an error
// here: the report says why (report.status()), so that `model check` can print all of it.
util::Result<CheckedModel> ReadCheckedModel(const std::filesystem::path& path, const ModelCheckOptions& options);

// The check of object `info.obj_id` of a BOP dataset, the file at `path` (MODELS/obj_NNNNNN.ply):
// read in millimetres (BOP's unit), never centred, and refused (kFailedPrecondition "FILE: ...",
// naming the diameter found and the fix) where CheckModel refuses it, unless models_info.json's
// diameter (`info.diameter_m`) agrees with the extent. What every command reading a dataset's
// models runs (BopDataset::LoadModel, pipeline::LoadObjectModels: eval, run, vote-bench, demo,
// train), once per model. Errors: those of ReadPly, and the refusal.
util::Result<CheckedModel> ReadDatasetModel(const std::filesystem::path& path, const BopModelInfo& info);

// The report as lines of text (`posevote model check` prints them): vertices and faces, units,
// diameter and box, origin, normals, warnings, and the verdict.
std::string FormatModelReport(const ModelReport& report);

// The models_info.json entry of a checked model: diameter, min and size from the report; no
// symmetries.
BopModelInfo ModelInfoFromReport(int obj_id, const ModelReport& report);

// Object symmetries from the command line (`--symmetry`, repeatable), in BOP's models_info.json
// terms:
//   continuous:AXIS       rotation by any angle about AXIS through the origin;
//   discrete:AXISDEG      the rotations by DEG, 2·DEG, ... about AXIS (360/DEG an integer ≥ 2),
//                         e.g. discrete:z90 (three turns), discrete:x180 (a flip);
// AXIS is x, y, z or three numbers "a,b,c" (then discrete:a,b,c:DEG). The discrete rotations
// of all specs are closed into the group they generate (identity left out, as BOP lists them):
// discrete:x180 with discrete:y180 gives the three 180° turns. Errors: kInvalidArgument naming
// the spec and what was expected, or a group of more than 360 elements.
util::Status ParseSymmetrySpecs(const std::vector<std::string>& specs, BopModelInfo& info);

}  // namespace posevote::io
