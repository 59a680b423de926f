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
#include "yk6d/model/model.hpp"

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
// The same form for a pose (R to 1e-9, t to 1e-4 mm), which parseObjectPose reads back.
std::string formatObjectPose(const geometry::Pose& T_m2b);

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

// The board in every photo: undistorted with `cal`, its pose found (or the reason it was not). Errors: a camera
// of another size than the photos, a chessboard, no photo with the board.
struct BoardViews {
  std::vector<AnnotatedPhoto> photos;  // one per frame, T_m2c not yet set
  std::vector<cv::Mat> undistorted;    // one per frame; empty where the photo is not used
};
Result<BoardViews> locateBoards(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames, const AnnotateOptions& opts = {});
// Labels and writes the used photos of `views` with the object at T_m2b (see annotate).
Result<AnnotateReport> writeAnnotated(BoardViews views, const Calibration& cal, const std::string& model_path, const geometry::Pose& T_m2b,
                                      const std::string& dataset_dir, const AnnotateOptions& opts = {});

// locateBoards, then writeAnnotated: DATASET_DIR/<split>/000000/... for `frames` (distorted as shot; `cal` undistorts them), with the object
// `model_path` at `T_m2b` on the board in every photo. Errors: a camera of another size than the photos, no
// photo with the board, a model that does not load. The split resumes: photos already written are kept.
Result<AnnotateReport> annotate(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames,
                                const std::string& model_path, const geometry::Pose& T_m2b, const std::string& dataset_dir,
                                const AnnotateOptions& opts = {});

// --weights: from a network's estimate in each photo to one object-on-board pose.

// The robust mean of per-photo estimates of the object on the board (model -> board): rotations by the chordal
// L2 mean (the nearest rotation to the mean matrix), translations by their mean. Estimates farther than
// max_deg or max_m from a first mean of the medians are dropped. Errors (naming the spread): fewer than half
// kept, or the kept ones still spread beyond the limits (the object moved, or the weights are another object's).
struct PoseMean {
  geometry::Pose T_m2b;
  int kept = 0, total = 0;
  double spread_deg = 0, spread_m = 0;  // median distance of the kept estimates from the mean
};
Result<PoseMean> robustMeanPose(const std::vector<geometry::Pose>& T_m2b, double max_deg = 15, double max_m = 0.03);

// Photo i's estimate of the object in the camera (a network's) in the board frame: T_b2c[i]^-1 x T_m2c[i].
// Photos that are not used, or have no estimate, give none.
std::vector<geometry::Pose> estimatesInBoardFrame(const BoardViews& views, const std::vector<std::optional<geometry::Pose>>& T_m2c);

struct RefineOptions {
  double scale = 1.0;           // images compared at this fraction of their size (speed)
  double canny_low = 20, canny_high = 60;  // edge thresholds on the blurred grey photo
  int board_edge_dilate = 1;    // board-print edges removed within this window (px, odd; 1: the edge pixels only,
                                // measured best: wider windows also remove the object's outline where it crosses them)
  double edge_clip_px = 8;      // an outline pixel farther than this from any photo edge costs this much (full size)
  int max_evaluations = 600;    // Nelder-Mead cost evaluations, over all restarts
  int restarts = 4;             // the simplex rebuilt at the best point while it still gains (Nelder-Mead stalls)
  double step_deg = 3, step_m = 0.005;  // the simplex's first size
  std::string device;           // renderer device ("" = default)
};

struct RefineReport {
  geometry::Pose T_m2b;
  double cost_before = 0, cost_after = 0;  // mean outline-to-edge distance over all photos (full-size px)
  int evaluations = 0;
};

// Refines the object-on-board pose over all photos jointly by render-and-compare: the outline of the object
// rendered at T_b2c[i] x T_m2b against photo i's edges, less the edges the board's own print explains (the
// board rendered at T_b2c[i]), by chamfer distance; Nelder-Mead (OpenCV's DownhillSolver) over the 6 DoF in the
// board frame. `photos` are undistorted, with K `camera`.
Result<RefineReport> refineObjectOnBoard(const model::Model& object, const BoardSpec& board, const geometry::PinholeCamera& camera,
                                         const std::vector<cv::Mat>& photos, const std::vector<geometry::Pose>& T_b2c,
                                         const geometry::Pose& T_m2b_init, const RefineOptions& opts = {});

// An overlay contact sheet of the split's first `max_images` photos (each with its 3D box and mask outline),
// for checking the annotation by eye. Returns the JPEG's path.
Result<std::string> annotateOverlays(const std::string& split_dir, const std::string& out_jpg, int max_images = 12);

}  // namespace yk6d::calib
