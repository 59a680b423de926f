// BOP dataset format (https://github.com/thodan/bop_toolkit/blob/master/docs/bop_datasets_format.md).
//
// DATASET/
//   camera.json                      {cx, cy, fx, fy, width, height, depth_scale}
//   models/models_info.json          {"<obj_id>": {diameter, min_x, min_y, min_z, size_x, size_y, size_z,
//                                                  symmetries_discrete?, symmetries_continuous?}}  (mm)
//   models/obj_XXXXXX.ply            mesh in mm, re-centred on its 3D box
//   SPLIT/SSSSSS/                    scene folder, at most 1000 images
//     rgb/IIIIII.jpg (or .png)       colour
//     depth/IIIIII.png               uint16, depth_mm = value * depth_scale
//     mask/IIIIII_GGGGGG.png         amodal mask of GT instance GGGGGG (0/255)
//     mask_visib/IIIIII_GGGGGG.png   visible mask
//     scene_camera.json              {"<im_id>": {cam_K (9, row-major), depth_scale}}
//     scene_gt.json                  {"<im_id>": [{cam_R_m2c (9, row-major), cam_t_m2c (3, mm), obj_id}, ...]}
//     scene_gt_info.json             {"<im_id>": [{bbox_obj, bbox_visib, px_count_all, px_count_valid,
//                                                  px_count_visib, visib_fract}, ...]}
//     scene_gt_kp.json               yk6d addition: {"<im_id>": [{obj_id, kp: [[u, v, vis] x 9]}, ...]},
//                                    same keys and list order as scene_gt.json; keypoint order in geometry/.
//                                    (No sigma: the trainer encodes depth under its own coding, pose_coding.hpp.)
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/labels.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/symmetry.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::generator::bop {

inline constexpr int kMaxImagesPerScene = 1000;

std::string sceneDirName(int scene_id);                  // "000042"
std::string imageStem(int im_id);                        // "000007"
std::string maskName(int im_id, int gt_index);           // "000007_000001.png"

// models_info.json entry, converted to metres.
struct ModelInfo {
  int obj_id = 0;
  double diameter = 0;          // metres
  geometry::Box3 box;           // metres, model frame
  geometry::Symmetries symmetries;
};

// One GT instance of one image as read back (metres).
struct GtInstance {
  int obj_id = 0;
  geometry::Pose pose;
  std::optional<BoxXywh> bbox_obj, bbox_visib;
  std::optional<int> px_count_all, px_count_valid, px_count_visib;
  std::optional<double> visib_fract;
  std::optional<std::array<Keypoint, geometry::kNumKeypoints>> keypoints;
};

struct ImageGt {
  int scene_id = 0, im_id = 0;
  geometry::PinholeCamera camera;  // K from scene_camera.json; size from the image file (or camera.json)
  double depth_scale = 1.0;        // mm per depth PNG unit
  std::string rgb_path, depth_path;
  std::vector<GtInstance> instances;
  bool K_from_camera_json = false;  // no scene_camera.json entry: K is camera.json's (a fallback; say so when used)
};

// One warning line for images whose K came from camera.json, or "" when none did.
std::string cameraFallbackWarning(const std::string& split_dir, const std::vector<ImageGt>& images);

// ---------------------------------------------------------------------------------------------- writer

struct WriterOptions {
  std::string split = "train_synt";  // split folder name
  int images_per_scene = 1000;       // <= 1000 (BOP)
  int jpeg_quality = 95;             // rgb/ as JPEG; 0 writes PNG
  double depth_scale = 0.1;          // mm per unit in depth PNGs (0.1 mm resolution, 6.5 m range)
};

// Writes samples into DATASET/SPLIT/ as BOP. Every file is written to a temporary name and renamed, and an
// image counts as done only once its per-image label record exists, so a killed run resumes exactly.
class Writer {
 public:
  // Writes camera.json and models/ (PLY in mm + models_info.json) unless identical ones exist.
  static Result<Writer> create(const std::string& dataset_dir, const WriterOptions& opts,
                               const std::vector<std::pair<int, const model::Model*>>& models,
                               const geometry::PinholeCamera& default_camera);
  // True if this image was completely written by an earlier run (its record exists, or its scene is closed).
  bool done(int scene_id, int im_id) const;
  // Writes the image files and the per-image record. Safe to call from several threads for distinct images.
  Result<bool> write(const Sample& s) const;
  // Assembles scene_camera.json, scene_gt.json, scene_gt_info.json and scene_gt_kp.json from the records of
  // im_ids [0, n_images) and removes the records. Fails if any image is missing.
  Result<bool> closeScene(int scene_id, int n_images) const;
  bool sceneClosed(int scene_id) const;
  const std::string& splitDir() const { return split_dir_; }

 private:
  std::string dataset_dir_, split_dir_;
  WriterOptions opts_;
};

// Writes a mesh as binary little-endian PLY in millimetres (vertices with normals, colours, texture coords).
Result<bool> writePlyMillimetres(const std::string& path, const model::Mesh& mesh_metres);

// ---------------------------------------------------------------------------------------------- reader

// A camera given on a command line: "fx,fy,cx,cy,width,height" (pixels) or the path of a BOP camera.json with
// those keys.
Result<geometry::PinholeCamera> parseCameraSpec(const std::string& spec);

// Reads models_info.json (mm -> m).
Result<std::map<int, ModelInfo>> readModelsInfo(const std::string& models_info_json);

// A BOP split folder (DATASET/SPLIT). Scene folders are found by listing; images come from scene_gt.json.
class Reader {
 public:
  static Result<Reader> open(const std::string& split_dir);
  const std::vector<int>& sceneIds() const { return scene_ids_; }
  // All GT images of one scene, in im_id order.
  Result<std::vector<ImageGt>> scene(int scene_id) const;
  std::string sceneDir(int scene_id) const;
  const std::string& splitDir() const { return split_dir_; }
  // DATASET/models (the split folder's parent + "/models").
  std::string modelsDir() const;

 private:
  std::string split_dir_;
  std::vector<int> scene_ids_;
};

}  // namespace yk6d::generator::bop
