// Ground truth from a user's own photos: the board's pose in every photo, composed with the object's pose on
// the board, labelled as the generator labels its renders (masks from the renderer, the image border counted as
// BOP counts it, keypoints with visibility) and written as a BOP split of undistorted photos.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "yk6d/calib/board.hpp"
#include "yk6d/calib/calibrate.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::calib {

// The board's pose in an undistorted photo (board -> camera, metres): IPPE on the corners, then
// Levenberg-Marquardt. Needs a ChArUco board (a chessboard has no up) and `min_corners` corners off one line.
struct BoardPose {
  geometry::Pose T_b2c;
  int corners = 0;
  double rms_px = 0;  // the corners' reprojection RMS at that pose
};
Result<BoardPose> boardPose(const BoardSpec& board, const geometry::PinholeCamera& camera, const BoardDetection& det, int min_corners = 6);

// "r11 r12 ... r33 tx ty tz": a rotation (row-major) and a translation in millimetres, spaces or commas
// between them; the rotation must be one (orthonormal within 1e-3, det +1). Returns metres.
Result<geometry::Pose> parseObjectPose(const std::string& text);

struct AnnotateOptions {
  std::string split = "train_real";  // the split folder written under the dataset
  int obj_id = 1;                    // BOP id of the object
  int min_corners = 10;              // fewer: the board pose turns by up to half a degree (measured, tests/test_calib.cpp)
  double max_board_rms_px = 2.0;     // a photo whose board pose fits worse is skipped
  int jpeg_quality = 95;             // rgb/ as JPEG; 0 writes PNG
  std::string device;                // renderer device ("" = default)
};

struct AnnotatedPhoto {
  std::string name;
  bool used = false;
  std::string reason;  // why it was skipped
  BoardPose board;
  geometry::Pose T_m2c;  // the object's pose in this photo (used ones)
  double visib_fract = 0;
};

struct AnnotateReport {
  std::string split_dir;
  std::vector<AnnotatedPhoto> photos;
  int written() const;
};

// Writes DATASET_DIR/<split>/000000/... for `frames` (distorted as shot; `cal` undistorts them), with the object
// `model_path` at `T_m2b` on the board in every photo. Errors: a camera of another size than the photos, no
// photo with the board, a model that does not load. The split resumes: photos already written are kept.
Result<AnnotateReport> annotate(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames,
                                const std::string& model_path, const geometry::Pose& T_m2b, const std::string& dataset_dir,
                                const AnnotateOptions& opts = {});

// An overlay contact sheet of the split's first `max_images` photos (each with its 3D box and mask outline),
// for checking the annotation by eye. Returns the JPEG's path.
Result<std::string> annotateOverlays(const std::string& split_dir, const std::string& out_jpg, int max_images = 12);

}  // namespace yk6d::calib
