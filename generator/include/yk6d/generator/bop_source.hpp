// BOP images as training samples: any BOP split (LINEMOD, LM-O, BlenderProc PBR, or one `yk6d generate`
// wrote) read into the same Sample the generator makes, so the same augmentations and the same batching
// apply. Labels come from the files: R, t and K from scene_gt.json / scene_camera.json, masks from mask/ and
// mask_visib/, keypoints from scene_gt_kp.json when present, else from the pose and models_info.json's box.
//
// Keypoint visibility without scene_gt_kp.json (docs/conventions.md):
//   - with a depth image: the generator's rule (keypointVisibility): occluded when the measured depth at the
//     keypoint's pixel is nearer than the point by more than visib_tolerance; a pixel without depth is visible;
//   - without one: occluded when its pixel lies in the instance's amodal mask but not in its visible mask, or in
//     another instance's visible mask; visible otherwise (self-occlusion cannot be seen without depth).
//   In both cases a keypoint outside the image (or behind the camera) is outside.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/config.hpp"
#include "yk6d/generator/labels.hpp"
#include "yk6d/geometry/depth.hpp"

namespace yk6d::generator {

struct BopSourceOptions {
  std::vector<int> objects;            // obj_ids to learn; empty = every object with a model
  std::string images;                  // file of "scene_id im_id" lines; "" = every image (see negatives)
  bool negatives = false;              // with images "": also keep the images that show none of `objects` (negatives);
                                       // only for splits that annotate every object they show (not LINEMOD's test)
  double visib_tolerance = 0.01;       // metres, the generator's occlusion rule
};

class BopSource {
 public:
  // Reads the split's GT (every scene needs scene_gt.json and scene_camera.json) and the dataset's models
  // (models/, else models_eval/). Errors name the file: a missing file, an object without a model, an images
  // list naming an image the split does not have.
  static Result<BopSource> open(const std::string& split_dir, const BopSourceOptions& opts = {});

  size_t size() const { return images_.size(); }
  const bop::ImageGt& image(size_t i) const { return images_[i]; }
  // Image i with its labels, no augmentation. Every GT instance is kept (objects not learnt are the caller's to
  // drop). Thread-safe. Errors name the file: undecodable images, masks or depth of another size.
  Result<Sample> load(size_t i) const;
  // load(i), then, all drawn from `image_seed`: background replacement with probability bg_replace (photos
  // from `photos`), in-plane rotation, HSV, blur and noise as `aug` configures them (generator keys).
  Result<Sample> loadAugmented(size_t i, std::uint64_t image_seed, const GeneratorConfig& aug, double bg_replace,
                               BackgroundPhotos* photos) const;

  const std::string& splitDir() const { return split_dir_; }
  const std::string& modelsDir() const { return models_dir_; }
  std::string modelPath(int obj_id) const;             // modelsDir()/obj_XXXXXX.ply
  const std::vector<int>& objIds() const { return obj_ids_; }
  const bop::ModelInfo& model(int obj_id) const { return models_.at(obj_id); }
  // Smallest and largest GT t_z of the selected objects (metres): the split's depth statistics.
  double minDepth() const { return z_min_; }
  double maxDepth() const { return z_max_; }

 private:
  std::string split_dir_, models_dir_;
  BopSourceOptions opts_;
  std::vector<int> obj_ids_;
  std::map<int, bop::ModelInfo> models_;
  std::vector<bop::ImageGt> images_;
  double z_min_ = 0, z_max_ = 0;
};

// Reads a file of "scene_id im_id" lines (blank lines and # comments skipped), or a BOP targets file
// (*.json, as test_targets_bop19.json: a list of {scene_id, im_id, obj_id, inst_count}; each image once).
Result<std::vector<std::pair<int, int>>> readImageList(const std::string& path);

}  // namespace yk6d::generator
