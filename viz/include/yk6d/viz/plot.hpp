// Small line charts drawn with OpenCV only: a grid of panels, one per metric (an Ultralytics-style results.png).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace yk6d::viz {

// One curve. x and y pair up by index (extra values in the longer one are ignored); points whose x or y is not
// finite are skipped and the line joins the finite points either side of them.
struct Series {
  std::string name;
  std::vector<double> x, y;
};

// A BGR (CV_8UC3) image on a white background: one panel_w x panel_h panel per series, `cols` panels per row,
// filled row by row, so the image is cols*panel_w wide and ceil(n/cols)*panel_h high (one blank row when
// `series` is empty). Each panel has the series name as its title, a frame, the y range as min/max tick labels,
// the x range labelled under the frame, the curve as a polyline with point markers, and a dashed Gaussian-smoothed
// curve when it has at least 5 points. A constant series is drawn as a flat line in the middle of the panel; a
// series with no finite points leaves an empty frame under its title. `cols` below 1 counts as 1 and panels are
// at least 64 x 48 pixels.
cv::Mat plotGrid(const std::vector<Series>& series, int cols = 5, int panel_w = 320, int panel_h = 240);

// Reads a CSV file whose first row is a header: the first column is x (e.g. epoch) and each further column
// becomes one Series named after its (trimmed) header cell, with x taken from the first column. Cells are
// trimmed of blanks and of one pair of surrounding double quotes; blank lines are skipped; "nan" and "inf" are
// accepted. On success `out` is replaced and true returned. On a file that cannot be read, has no header, or has
// a row with the wrong number of cells or a cell that is not a number, returns false, leaves `out` unchanged and
// sets `error` to "<path>: <problem>" (with ":<line>" after the path when the problem is on a line).
bool readCsvSeries(const std::string& path, std::vector<Series>& out, std::string& error);

}  // namespace yk6d::viz
