// A printed calibration board: its description (board.yaml or an inline spec), the printable image, its
// corners in the board frame, and their detection in a photo with sub-pixel accuracy.
//
// Board frame (metres): origin at the top-left corner of the grid of squares as printed (the PNG's top left),
// x to the right along the squares' columns, y down the sheet, z into the sheet. Inner corner (i, j), with
// i in 0..squares_x-2 and j in 0..squares_y-2, lies at ((i+1) s, (j+1) s, 0) and has id j (squares_x-1) + i.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "yk6d/core/result.hpp"
#include "yk6d/model/mesh.hpp"

namespace yk6d::calib {

enum class BoardType { Chessboard, Charuco };

struct BoardSpec {
  BoardType type = BoardType::Charuco;
  int squares_x = 7;             // squares across the sheet (columns)
  int squares_y = 5;             // squares down the sheet (rows)
  double square_m = 0.040;       // side of one square, metres
  double marker_m = 0.030;       // ChArUco: side of one ArUco marker, metres (< square_m)
  std::string dict = "DICT_5X5_100";  // ChArUco: OpenCV's predefined dictionary name
  double margin_m = 0.010;       // white border around the grid on the printed sheet, metres
  int dpi = 300;                 // the PNG's resolution

  int innerX() const { return squares_x - 1; }
  int innerY() const { return squares_y - 1; }
  int cornerCount() const { return innerX() * innerY(); }
  // Inner corner `id` in the board frame (metres).
  Eigen::Vector3d corner(int id) const;
  // The one-line inline form: "chessboard:9x6:25" (inner corners, square in mm) or
  // "charuco:7x5:40:30:DICT_5X5_100" (squares, square and marker in mm, dictionary).
  std::string inlineForm() const;
};

// A board from `spec`: the path of a board.yaml, or an inline form (see BoardSpec::inlineForm). Errors name
// the file or the spec and the problem.
Result<BoardSpec> parseBoard(const std::string& spec);
// Checks sizes, counts and the dictionary (that it holds enough markers); "" when the board is valid.
std::string validateBoard(const BoardSpec& b);

// board.yaml: the board's description in millimetres, as printed (a comment per key). Written atomically.
Result<bool> writeBoardYaml(const BoardSpec& b, const std::string& path);
// The printed sheet's layout: squares on whole pixels, so its scale is exact.
struct SheetLayout {
  cv::Size size_px;        // the whole sheet
  int square_px = 0;       // one square
  int margin_px = 0;       // the border on each side
  double px_per_m = 0;     // the PNG's scale (square_px / square_m): dpi / 25.4 mm but for the square's rounding
  // The sheet's top-left corner in the board frame (metres): the grid starts margin_px in.
  double originOffsetM() const { return margin_px / px_per_m; }
};
SheetLayout sheetLayout(const BoardSpec& b);
// The printable sheet: 8-bit grey, dpi pixels per inch, the grid plus its margin.
cv::Mat drawBoard(const BoardSpec& b);
// The printed sheet as a textured quad in the board frame (z = 0, the print facing -z), to render the board as a
// camera sees it.
model::Mesh sheetMesh(const BoardSpec& b);
// PNG bytes of drawBoard with the resolution recorded (pHYs), written atomically.
Result<bool> writeBoardPng(const BoardSpec& b, const std::string& path);

// Corners of one photo: image points (pixels, OpenCV convention: pixel centres at integers) and their ids.
struct BoardDetection {
  std::vector<cv::Point2f> image_px;
  std::vector<int> ids;
  int markers = 0;  // ChArUco: markers found
  std::vector<cv::Point3f> objectPoints(const BoardSpec& b) const;  // the ids' corners, metres
  // The corners lie on at least two board rows and two columns (else the homography is undetermined).
  bool spansAPlane(const BoardSpec& b) const;
};

// Finds the board in a grey or BGR photo. No board: an empty detection. A chessboard is found whole or not at
// all, and its corner order may start at any corner (a chessboard has no up): it calibrates but gives no board
// frame. A ChArUco board gives each corner its id, also when part of the board is hidden.
BoardDetection detectBoard(const BoardSpec& b, const cv::Mat& image);

}  // namespace yk6d::calib
