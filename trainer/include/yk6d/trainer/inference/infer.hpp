// Running a trained network: on a BOP split (for `yk6d eval --weights`) or on image files (`yk6d predict`).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/network/decode.hpp"
#include "yk6d/eval/evaluate.hpp"

namespace yk6d::trainer {

struct InferOptions {
  DecodeOptions decode;        // conf, iou, max_det (depth range comes from the checkpoint)
  int imgsz = 0;               // network input side; 0 = the checkpoint's
  // true: each side padded only to a multiple of 32 (640 x 480 runs as 640 x 480; Ultralytics' predict does the
  // same); false: to imgsz x imgsz. Unset: as the checkpoint was trained (CheckpointMeta::rect). The scale is the
  // same either way. ONNX exports are always square.
  std::optional<bool> rect;
  int batch = 8;               // images per forward pass
  std::string overlay_dir;     // "" = no overlays; else images with the predicted 3D boxes (and GT, for BOP)
  int max_overlays = 16;       // at most this many overlay images
  std::vector<std::pair<int, int>> images;  // BOP: (scene_id, im_id) to run on; empty = every image
};

// The network input side for a run on `net`: `requested` (> 0) or the checkpoint's; a multiple of 32 of at
// least 64, and for an ONNX export its static side, which also refuses `rect` = true (its input is square).
Result<int> runInputSize(const LoadedNet& net, int requested, std::optional<bool> rect = std::nullopt);

// Estimates for every image of the split (BOP results rows, time = forward + decode seconds per image).
Result<std::vector<eval::PoseEstimate>> predictBop(LoadedNet& net, const std::string& dataset_dir, const std::string& split,
                                             const InferOptions& opts);

// Detections on one BGR image (8-bit, 3 channels) with intrinsics `camera` (scaled to the image's size when it
// is another); `seconds`: forward + decode time. No overlays (see drawPredictions).
Result<std::vector<Detection>> predictImage(LoadedNet& net, const cv::Mat& bgr, const geometry::PinholeCamera& camera,
                                            const InferOptions& opts, double* seconds = nullptr);

// Draws detections (3D boxes, axes, names and scores) on the image predictImage ran on.
void drawPredictions(cv::Mat& bgr, const geometry::PinholeCamera& camera, const std::vector<Detection>& dets, const ObjectTable& objects);

// Detections on image files with intrinsics `camera` (its size is that of the images K belongs to; other image
// sizes are handled by scaling K). Writes overlays to opts.overlay_dir when set.
Result<std::vector<std::vector<Detection>>> predictImages(LoadedNet& net, const std::vector<std::string>& images,
                                                         const geometry::PinholeCamera& camera, const InferOptions& opts);

// Video files and cameras (OpenCV VideoCapture): a camera index ("0") or a file with a video extension
// (.mp4 .avi .mov .mkv .webm .m4v .mpg .mpeg .wmv, any case).
bool isVideoSource(const std::string& source);
// A camera index: one or more digits ("0"), as VideoCapture(int) takes; anything else names a file.
bool isCameraIndex(const std::string& source);

struct StreamOptions {
  std::string video_out;         // annotated video ("" = none): .mp4 is written as mp4v, anything else as MJPG
  bool draw = true;              // false: the video gets the frames as read, without 3D boxes
  bool pipeline = true;          // reading and writing on their own threads beside the network (false: one thread)
  bool idle_io = false;          // pipelined: a file's reader and the writer under SCHED_IDLE, on the cores the network leaves.
                                 // A few % on a quiet machine; under other load they starve (docs/deploy.md)
  bool fresh = true;             // a live source: when the network is free and the newest frame is older than half the
                                 // camera's period, wait for the next one rather than run it (a fresher pose, a few %
                                 // fewer poses a second); false: always run the newest at once
  std::string jsonl_out;         // one JSON line per frame: frame, time_s, poses ("" = none)
  std::int64_t max_frames = 0;   // 0 = until the source ends
  std::function<bool()> stop;    // polled before each frame (Ctrl-C); may be empty
};

// One frame's time in each stage of the predict path (seconds; 0 where a stage did not run).
struct StageSeconds {
  double read = 0;       // video decode (VideoCapture::read)
  double letterbox = 0;  // letterbox and the input tensor
  double network = 0;    // the forward pass
  double heads = 0;      // decoding the heads into poses (NMS, PnP where asked)
  double draw = 0;       // 3D-box overlay
  double encode = 0;     // video encode
  double json = 0;       // the JSON line
  double total() const { return read + letterbox + network + heads + draw + encode + json; }
};

struct StreamFrame {
  std::int64_t index = 0;        // 0-based frame number
  double seconds = 0;            // forward + decode
  double latency = 0;            // frame in (its read returned) -> pose out (decode ends); a file's includes the read-ahead queue
  std::int64_t dropped = 0;      // a live source: frames dropped since the previous one (the network was busy)
  StageSeconds stages;
  std::vector<Detection> dets;
};

// Frames for predictFrames. live: a camera, which delivers at its own pace; only its newest frame is taken and
// the ones the network had no time for are dropped (StreamFrame::dropped), so latency stays one frame.
struct FrameSource {
  std::function<bool(cv::Mat&)> read;  // the next BGR frame; false (or an empty frame) at the end
  bool live = false;
  double fps = 30;                     // the annotated video's frame rate (<= 0: 30)
};

// Runs the network on every frame `source` gives (predictStream's work; a test or an app passes its own source).
// `name` is for messages. Pipelined (StreamOptions::pipeline): reading on one thread, the network on the
// caller's, drawing and writing on a third; `on_frame` is called on that third thread, in frame order, after
// the frame's outputs are written. The same poses as one thread, frame for frame.
Result<std::int64_t> predictFrames(LoadedNet& net, const FrameSource& source, const std::string& name, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame);

// Runs the network on every frame of `source` with intrinsics `camera` (scaled to the frames' size). The outputs
// are written under a ".partial" name and renamed when the stream ends, so a killed run leaves no complete-looking file.
// Returns the number of frames; `on_frame` (may be empty) sees each one.
Result<std::int64_t> predictStream(LoadedNet& net, const std::string& source, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame);

}  // namespace yk6d::trainer
