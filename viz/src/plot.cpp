#include "yk6d/viz/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "yk6d/core/csv.hpp"

namespace yk6d::viz {

namespace {

constexpr int kShift = 4;  // sub-pixel drawing: OpenCV's shift argument takes fixed-point coordinates
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.4;
const cv::Scalar kWhite(255, 255, 255);
const cv::Scalar kTitleColor(30, 30, 30);
const cv::Scalar kLabelColor(70, 70, 70);
const cv::Scalar kFrameColor(150, 150, 150);
const cv::Scalar kGuideColor(232, 232, 232);
const cv::Scalar kCurveColor(180, 119, 31);   // matplotlib's tab:blue, BGR
const cv::Scalar kSmoothColor(14, 127, 255);  // matplotlib's tab:orange, BGR

cv::Point fixedPoint(const cv::Point2d& p) {
  return {static_cast<int>(std::lround(p.x * (1 << kShift))), static_cast<int>(std::lround(p.y * (1 << kShift)))};
}

std::string formatNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v == 0.0 ? 0.0 : v);  // no "-0"
  return buf;
}

cv::Size textSize(const std::string& s) {
  int baseline = 0;
  return cv::getTextSize(s, kFont, kFontScale, 1, &baseline);
}

void putText(cv::Mat& img, const std::string& s, cv::Point org, const cv::Scalar& color) {
  cv::putText(img, s, org, kFont, kFontScale, color, 1, cv::LINE_AA);
}

// Shortens s with a trailing "..." until it is at most max_w pixels wide.
std::string elide(const std::string& s, int max_w) {
  if (textSize(s).width <= max_w) return s;
  std::string t = s;
  while (!t.empty() && textSize(t + "...").width > max_w) t.pop_back();
  return t + "...";
}

// Maps [lo, hi] onto [0, 1] without overflowing when hi - lo is beyond the double range; a degenerate range
// (lo == hi) maps everything to 0.5.
struct Axis {
  double lo = 0.0, half_range = 0.0;
  Axis(double min_v, double max_v) : lo(min_v), half_range(max_v / 2 - min_v / 2) {}
  bool degenerate() const { return !(half_range > 0.0); }
  double operator()(double v) const { return degenerate() ? 0.5 : (v / 2 - lo / 2) / half_range; }
};

// Gaussian smoothing with sigma 3 and scipy's defaults (kernel truncated at 4 sigma, reflecting boundaries), as
// Ultralytics' results.png uses.
std::vector<double> gaussianSmooth(const std::vector<double>& y, double sigma = 3.0) {
  const int n = static_cast<int>(y.size());
  const int radius = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> w(2 * radius + 1);
  double sum = 0.0;
  for (int k = -radius; k <= radius; ++k) sum += w[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
  for (double& v : w) v /= sum;
  auto reflect = [n](int i) {
    while (i < 0 || i >= n) i = i < 0 ? -i - 1 : 2 * n - i - 1;
    return i;
  };
  std::vector<double> out(n, 0.0);
  for (int i = 0; i < n; ++i)
    for (int k = -radius; k <= radius; ++k) out[i] += w[k + radius] * y[reflect(i + k)];
  return out;
}

// A polyline drawn as dashes of `dash` pixels separated by `gap` pixels, the pattern running on across vertices.
void drawDashed(cv::Mat& img, const std::vector<cv::Point2d>& pts, const cv::Scalar& color, int thickness,
                double dash = 6.0, double gap = 4.0) {
  bool on = true;
  double left = dash;  // length left in the current dash or gap
  for (size_t i = 1; i < pts.size(); ++i) {
    cv::Point2d a = pts[i - 1];
    const cv::Point2d b = pts[i];
    double seg = std::hypot(b.x - a.x, b.y - a.y);
    while (seg > 1e-9) {
      const double step = std::min(left, seg);
      const cv::Point2d c = a + (b - a) * (step / seg);
      if (on) cv::line(img, fixedPoint(a), fixedPoint(c), color, thickness, cv::LINE_AA, kShift);
      a = c;
      seg -= step;
      left -= step;
      if (left <= 1e-9) {
        on = !on;
        left = on ? dash : gap;
      }
    }
  }
}

void drawPanel(cv::Mat& img, const cv::Rect& panel, const Series& s) {
  const int w = panel.width, h = panel.height;
  // Margins: room for the title above, y labels on the left and x labels below; shrunk for small panels.
  const int ml = std::min(58, w * 3 / 10), mr = std::min(12, w / 20);
  const int mt = std::min(24, h / 4), mb = std::min(22, h / 4);
  const cv::Rect frame(panel.x + ml, panel.y + mt, w - ml - mr, h - mt - mb);

  const std::string title = elide(s.name, w - 8);
  const cv::Size ts = textSize(title);
  putText(img, title, {panel.x + (w - ts.width) / 2, panel.y + std::max(ts.height + 2, mt - 8)}, kTitleColor);

  // Finite points, in the given order.
  std::vector<double> xs, ys;
  const size_t n_in = std::min(s.x.size(), s.y.size());
  for (size_t i = 0; i < n_in; ++i)
    if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
      xs.push_back(s.x[i]);
      ys.push_back(s.y[i]);
    }

  if (xs.empty()) {
    cv::rectangle(img, frame, kFrameColor, 1);
    return;
  }

  const auto [xmin_it, xmax_it] = std::minmax_element(xs.begin(), xs.end());
  const auto [ymin_it, ymax_it] = std::minmax_element(ys.begin(), ys.end());
  const double xmin = *xmin_it, xmax = *xmax_it, ymin = *ymin_it, ymax = *ymax_it;
  const Axis ax(xmin, xmax), ay(ymin, ymax);

  // Data range spans the inner 90% of the frame so the curve does not sit on the border.
  const double inner_l = frame.x + 0.05 * frame.width, inner_w = 0.9 * frame.width;
  const double inner_b = frame.y + 0.95 * frame.height, inner_h = 0.9 * frame.height;
  auto toPixel = [&](double x, double y) { return cv::Point2d(inner_l + ax(x) * inner_w, inner_b - ay(y) * inner_h); };

  // Guides and tick labels at the y extremes (one at the middle for a constant series).
  const int label_right = frame.x - 5;
  auto yTick = [&](double v) {
    const int py = static_cast<int>(std::lround(toPixel(xmin, v).y));
    cv::line(img, {frame.x + 1, py}, {frame.br().x - 2, py}, kGuideColor, 1);
    cv::line(img, {frame.x - 3, py}, {frame.x, py}, kFrameColor, 1);
    const std::string label = formatNumber(v);
    const cv::Size ls = textSize(label);
    putText(img, label, {std::max(panel.x + 2, label_right - ls.width), py + ls.height / 2}, kLabelColor);
  };
  yTick(ymax);
  if (!ay.degenerate()) yTick(ymin);

  // x range under the frame: min at the left, max at the right (one centred label when constant).
  const int label_y = std::min(frame.br().y + 14, panel.br().y - 3);
  const std::string xl = formatNumber(xmin), xr = formatNumber(xmax);
  if (ax.degenerate()) {
    putText(img, xl, {frame.x + (frame.width - textSize(xl).width) / 2, label_y}, kLabelColor);
  } else {
    putText(img, xl, {frame.x, label_y}, kLabelColor);
    putText(img, xr, {frame.br().x - textSize(xr).width, label_y}, kLabelColor);
  }
  cv::rectangle(img, frame, kFrameColor, 1);

  std::vector<cv::Point2d> pts(xs.size());
  for (size_t i = 0; i < xs.size(); ++i) pts[i] = toPixel(xs[i], ys[i]);

  std::vector<cv::Point> fixed(pts.size());
  std::transform(pts.begin(), pts.end(), fixed.begin(), fixedPoint);
  if (fixed.size() >= 2)
    cv::polylines(img, std::vector<std::vector<cv::Point>>{fixed}, false, kCurveColor, 2, cv::LINE_AA, kShift);
  const int marker_r = pts.size() > 60 ? 2 : 3;
  for (const auto& p : fixed) cv::circle(img, p, marker_r << kShift, kCurveColor, cv::FILLED, cv::LINE_AA, kShift);
  // The smoothed trend goes on top so that it stays visible over dense markers.
  if (pts.size() >= 5) {
    const std::vector<double> sm = gaussianSmooth(ys);
    std::vector<cv::Point2d> spts(xs.size());
    for (size_t i = 0; i < xs.size(); ++i) spts[i] = toPixel(xs[i], sm[i]);
    drawDashed(img, spts, kSmoothColor, 2);
  }
}

}  // namespace

cv::Mat plotGrid(const std::vector<Series>& series, int cols, int panel_w, int panel_h) {
  cols = std::max(cols, 1);
  panel_w = std::max(panel_w, 64);
  panel_h = std::max(panel_h, 48);
  const int n = static_cast<int>(series.size());
  const int rows = std::max(1, (n + cols - 1) / cols);
  cv::Mat img(rows * panel_h, cols * panel_w, CV_8UC3, kWhite);
  for (int i = 0; i < n; ++i) drawPanel(img, {(i % cols) * panel_w, (i / cols) * panel_h, panel_w, panel_h}, series[i]);
  return img;
}

bool readCsvSeries(const std::string& path, std::vector<Series>& out, std::string& error) {
  auto rows = csv::readFile(path);
  if (!rows) {
    error = rows.error();
    return false;
  }
  if (rows->empty()) {
    error = path + ": no header row (empty file)";
    return false;
  }
  const std::vector<std::string>& header = rows->front().cells;
  const size_t n_cells = header.size();
  std::vector<Series> series;
  for (size_t c = 1; c < n_cells; ++c) series.push_back({header[c].empty() ? "column " + std::to_string(c + 1) : header[c], {}, {}});
  for (size_t r = 1; r < rows->size(); ++r) {
    const csv::Row& row = (*rows)[r];
    const std::string where = path + ":" + std::to_string(row.line_no) + ": ";
    if (row.cells.size() != n_cells) {
      error = where + "expected " + std::to_string(n_cells) + " cells (as in the header), found " + std::to_string(row.cells.size());
      return false;
    }
    std::vector<double> values(n_cells);
    for (size_t c = 0; c < n_cells; ++c)
      if (!csv::parseNumber(row.cells[c], values[c])) {
        const std::string col = c == 0 ? std::string("x") : "'" + series[c - 1].name + "'";
        error = where + "column " + std::to_string(c + 1) + " (" + col + "): " +
                (row.cells[c].empty() ? std::string("empty cell") : "'" + row.cells[c] + "' is not a number");
        return false;
      }
    for (size_t c = 1; c < n_cells; ++c) {
      series[c - 1].x.push_back(values[0]);
      series[c - 1].y.push_back(values[c]);
    }
  }
  out = std::move(series);
  return true;
}

}  // namespace yk6d::viz
