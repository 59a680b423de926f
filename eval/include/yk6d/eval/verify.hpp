// Render-and-compare: how well a pose of a known model explains a photo. The model is drawn at the pose through
// the photo's camera (no background, no lights beyond a head lamp); the score is the normalised cross-correlation
// of the drawn and the photo's grey levels inside the drawn silhouette: 1 for the same pattern up to gain and
// offset, so lighting changes it little. Used to choose between poses the network cannot tell apart from its own
// features, such as a flat object's planar twin (geometry::planarTwin).
#pragma once

#include <map>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/eval/evaluate.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::eval {

class PoseVerifier {
 public:
  // One renderer (a GPU if there is one, else lavapipe) and the objects' models by obj_id, in the frame the poses
  // refer to (model::Model's re-centred one).
  static Result<PoseVerifier> create(const std::map<int, model::Model>& models);
  PoseVerifier(PoseVerifier&&) noexcept;
  PoseVerifier& operator=(PoseVerifier&&) noexcept;
  ~PoseVerifier();

  bool knows(int obj_id) const;
  // The scores of `candidates` of object `obj_id` in the BGR photo `bgr` taken by `camera` (its size), in
  // [-1, 1]; -1 for a candidate whose silhouette covers under 50 pixels of the photo.
  Result<std::vector<double>> scores(const cv::Mat& bgr, const geometry::PinholeCamera& camera, int obj_id,
                                     const std::vector<geometry::Pose>& candidates);

 private:
  struct Impl;
  explicit PoseVerifier(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The models of a dataset's objects by obj_id, for drawing: the assets a yk6d dataset was rendered from (its
// yk6d_generate.yaml names them; full textures, the same scale and frame), else its own PLYs (BOP's models,
// vertex colours, in their file's frame as BOP's poses are).
Result<std::map<int, model::Model>> datasetModels(const std::string& dataset_dir);

// Flat objects (geometry::thinBoxAxis of the model's box): each estimate of one on the split's images is kept or
// replaced by its planar twin, whichever scores higher. The photos and cameras are the split's (bop::Reader);
// estimates of objects without a model here are left as they are. Returns how many were replaced.
Result<int> verifyPlanarTwins(const std::string& split_dir, const std::map<int, model::Model>& models, std::vector<PoseEstimate>& estimates);

}  // namespace yk6d::eval
