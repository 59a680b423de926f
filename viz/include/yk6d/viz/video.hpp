// Opening a video file or a camera quietly: OpenCV logs every backend it tries on a bad file, and FFmpeg adds
// its own line ("moov atom not found"). The caller reports one error instead.
#pragma once

#include <string>

#include <opencv2/videoio.hpp>

namespace yk6d::viz {

// Opens `source` into `cap`: with `camera`, the index in `source` (/dev/videoN) through V4L2, as Linux cameras
// are (CAP_ANY would also probe gphoto2 and FireWire over libusb, slowly, and those backends leak what they
// allocate when no camera is there); else the file through FFmpeg. A user's own OPENCV_FFMPEG_LOGLEVEL stays.
// Returns cap.isOpened().
bool openVideoQuietly(cv::VideoCapture& cap, const std::string& source, bool camera = false);

}  // namespace yk6d::viz
