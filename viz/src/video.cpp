#include "yk6d/viz/video.hpp"

#include <cstdlib>

#include <opencv2/core/utils/logger.hpp>

namespace yk6d::viz {

bool openVideoQuietly(cv::VideoCapture& cap, const std::string& source, bool camera) {
  // OpenCV reads the FFmpeg level when it first opens FFmpeg.
  ::setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", /*overwrite=*/0);  // AV_LOG_QUIET
  const auto level = cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  if (camera) cap.open(std::stoi(source), cv::CAP_V4L2);
  else cap.open(source, cv::CAP_FFMPEG);
  cv::utils::logging::setLogLevel(level);
  return cap.isOpened();
}

}  // namespace yk6d::viz
