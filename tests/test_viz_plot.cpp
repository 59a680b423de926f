// viz/plot: the results.png line-chart grid (image size and layout, where curves land, degenerate series) and
// the CSV reader behind it (values, names, errors naming file and line).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <string>
#include <unistd.h>
#include <vector>

#include "yk6d/viz/plot.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
namespace viz = yk6d::viz;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// The raw curve and markers are blue (B well above R); the smoothed curve is orange (R well above B); text,
// frame and guides are grey.
bool isBlue(const cv::Vec3b& p) { return p[0] > p[2] + 60; }
bool isOrange(const cv::Vec3b& p) { return p[2] > p[0] + 60; }
bool isWhite(const cv::Vec3b& p) { return p[0] == 255 && p[1] == 255 && p[2] == 255; }

template <class Pred>
std::vector<cv::Point> pixelsWhere(const cv::Mat& img, const cv::Rect& roi, Pred pred) {
  std::vector<cv::Point> pts;
  for (int y = roi.y; y < roi.br().y; ++y)
    for (int x = roi.x; x < roi.br().x; ++x)
      if (pred(img.at<cv::Vec3b>(y, x))) pts.emplace_back(x, y);
  return pts;
}

double meanRow(const std::vector<cv::Point>& pts) {
  double s = 0.0;
  for (const auto& p : pts) s += p.y;
  return s / static_cast<double>(pts.size());
}

viz::Series makeSeries(const std::string& name, const std::vector<double>& y) {
  viz::Series s{name, {}, y};
  for (size_t i = 0; i < y.size(); ++i) s.x.push_back(static_cast<double>(i + 1));
  return s;
}

fs::path tempFile(const std::string& name, const std::string& content) {
  const fs::path p = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_viz_plot_" + std::to_string(::getpid()) + "_" + name));
  std::ofstream(p, std::ios::binary) << content;
  return p;
}

}  // namespace

TEST(PlotGrid, SizeIsColsTimesPanelByRowsTimesPanel) {
  std::vector<viz::Series> series;
  for (int i = 0; i < 7; ++i) series.push_back(makeSeries("s" + std::to_string(i), {1, 2, 3, 4, 5, 6}));
  const cv::Mat a = viz::plotGrid(series);  // 5 columns of 320 x 240, 2 rows
  EXPECT_EQ(a.type(), CV_8UC3);
  EXPECT_EQ(a.cols, 5 * 320);
  EXPECT_EQ(a.rows, 2 * 240);
  const cv::Mat b = viz::plotGrid(series, 3, 200, 150);  // 3 rows
  EXPECT_EQ(b.cols, 3 * 200);
  EXPECT_EQ(b.rows, 3 * 150);
  const cv::Mat c = viz::plotGrid(series, 7, 100, 80);  // exactly one row
  EXPECT_EQ(c.cols, 7 * 100);
  EXPECT_EQ(c.rows, 80);
}

TEST(PlotGrid, BackgroundIsWhiteAndUnusedPanelsStayBlank) {
  const cv::Mat img = viz::plotGrid({makeSeries("loss", {3, 2, 1.5, 1.2, 1.0})}, 3, 200, 150);
  // Corners of the used panel and the whole of the two unused panels are white.
  EXPECT_TRUE(isWhite(img.at<cv::Vec3b>(0, 0)));
  EXPECT_TRUE(isWhite(img.at<cv::Vec3b>(149, 199)));
  EXPECT_TRUE(pixelsWhere(img, {200, 0, 400, 150}, [](const cv::Vec3b& p) { return !isWhite(p); }).empty());
  // The used panel has something drawn in it.
  EXPECT_FALSE(pixelsWhere(img, {0, 0, 200, 150}, [](const cv::Vec3b& p) { return !isWhite(p); }).empty());
}

TEST(PlotGrid, NoSeriesGivesOneBlankRow) {
  const cv::Mat img = viz::plotGrid({}, 4, 100, 80);
  EXPECT_EQ(img.cols, 400);
  EXPECT_EQ(img.rows, 80);
  EXPECT_EQ(cv::countNonZero(img.reshape(1) != 255), 0);
}

TEST(PlotGrid, RisingCurveIsHigherOnTheRightFallingCurveLower) {
  std::vector<double> up, down;
  for (int i = 0; i < 20; ++i) {
    up.push_back(0.1 + 0.03 * i);
    down.push_back(5.0 - 0.2 * i);
  }
  const int w = 320, h = 240;
  const cv::Mat img = viz::plotGrid({makeSeries("metrics/mAP50", up), makeSeries("train/box_loss", down)}, 2, w, h);
  for (int panel = 0; panel < 2; ++panel) {
    const auto left = pixelsWhere(img, {panel * w, 0, w / 3, h}, isBlue);
    const auto right = pixelsWhere(img, {panel * w + 2 * w / 3, 0, w / 3, h}, isBlue);
    ASSERT_GT(left.size(), 20u) << "panel " << panel;
    ASSERT_GT(right.size(), 20u) << "panel " << panel;
    if (panel == 0)
      EXPECT_LT(meanRow(right), meanRow(left) - h / 4.0) << "rising curve should end near the top";
    else
      EXPECT_GT(meanRow(right), meanRow(left) + h / 4.0) << "falling curve should end near the bottom";
  }
  // Curves stay inside their own panel: nothing blue at the shared border column.
  EXPECT_TRUE(pixelsWhere(img, {w - 1, 0, 2, h}, isBlue).empty());
}

TEST(PlotGrid, SmoothedDashedCurveOnlyFromFivePoints) {
  const cv::Mat five = viz::plotGrid({makeSeries("a", {1, 3, 2, 5, 4})}, 1);
  const cv::Mat four = viz::plotGrid({makeSeries("a", {1, 3, 2, 5})}, 1);
  EXPECT_GT(pixelsWhere(five, {0, 0, five.cols, five.rows}, isOrange).size(), 20u);
  EXPECT_TRUE(pixelsWhere(four, {0, 0, four.cols, four.rows}, isOrange).empty());
  EXPECT_GT(pixelsWhere(four, {0, 0, four.cols, four.rows}, isBlue).size(), 20u);
}

TEST(PlotGrid, ConstantSeriesIsAFlatLine) {
  const cv::Mat img = viz::plotGrid({makeSeries("lr", std::vector<double>(10, 0.01))}, 1, 320, 240);
  const auto blue = pixelsWhere(img, {0, 0, img.cols, img.rows}, isBlue);
  ASSERT_GT(blue.size(), 50u);
  int ymin = img.rows, ymax = 0, xmin = img.cols, xmax = 0;
  for (const auto& p : blue) {
    ymin = std::min(ymin, p.y), ymax = std::max(ymax, p.y);
    xmin = std::min(xmin, p.x), xmax = std::max(xmax, p.x);
  }
  EXPECT_LE(ymax - ymin, 8);       // markers and line only: one thin band
  EXPECT_GT(xmax - xmin, 320 / 2);  // spread across the panel
  EXPECT_NEAR((ymin + ymax) / 2.0, 240 / 2.0, 240 / 6.0);
}

TEST(PlotGrid, NonFiniteValuesAreSkipped) {
  const std::vector<double> y = {1.0, kNaN, 2.0, kInf, 3.0, -kInf, 4.0, 5.0};
  const cv::Mat img = viz::plotGrid({makeSeries("with_nan", y)}, 1, 320, 240);
  const auto left = pixelsWhere(img, {0, 0, 320 / 3, 240}, isBlue);
  const auto right = pixelsWhere(img, {2 * 320 / 3, 0, 320 / 3, 240}, isBlue);
  ASSERT_FALSE(left.empty());
  ASSERT_FALSE(right.empty());
  EXPECT_LT(meanRow(right), meanRow(left));  // the finite values still rise
  // A NaN x is skipped too.
  viz::Series s = makeSeries("nan_x", {1, 2, 3});
  s.x[1] = kNaN;
  EXPECT_NO_THROW(viz::plotGrid({s}));
}

TEST(PlotGrid, AllNaNOrEmptySeriesDrawsTitleAndFrameOnly) {
  const int w = 320, h = 240;
  const cv::Mat img = viz::plotGrid({makeSeries("all_nan", {kNaN, kNaN, kNaN}), viz::Series{"empty", {}, {}}}, 2, w, h);
  for (int panel = 0; panel < 2; ++panel) {
    const cv::Rect r(panel * w, 0, w, h);
    EXPECT_TRUE(pixelsWhere(img, r, isBlue).empty());
    EXPECT_TRUE(pixelsWhere(img, r, isOrange).empty());
    // Title: dark pixels in the top band.
    EXPECT_FALSE(pixelsWhere(img, {panel * w, 0, w, 22}, [](const cv::Vec3b& p) { return p[0] < 128; }).empty());
  }
}

TEST(PlotGrid, SinglePointDrawsAMarker) {
  const cv::Mat img = viz::plotGrid({viz::Series{"one", {7.0}, {0.5}}}, 1, 320, 240);
  const auto blue = pixelsWhere(img, {0, 0, img.cols, img.rows}, isBlue);
  ASSERT_FALSE(blue.empty());
  int ymin = img.rows, ymax = 0, xmin = img.cols, xmax = 0;
  for (const auto& p : blue) {
    ymin = std::min(ymin, p.y), ymax = std::max(ymax, p.y);
    xmin = std::min(xmin, p.x), xmax = std::max(xmax, p.x);
  }
  EXPECT_LE(xmax - xmin, 8);
  EXPECT_LE(ymax - ymin, 8);
}

TEST(PlotGrid, MismatchedLengthsAndHugeRangesDoNotCrash) {
  viz::Series s{"mismatch", {1, 2, 3, 4, 5, 6}, {1, 2, 3}};
  viz::Series huge{"huge", {1, 2, 3}, {-1e308, 0, 1e308}};
  cv::Mat img;
  EXPECT_NO_THROW(img = viz::plotGrid({s, huge}, 2, 10, 10));  // panels below the minimum size are enlarged
  EXPECT_GE(img.cols, 2 * 10);
  EXPECT_FALSE(pixelsWhere(img, {0, 0, img.cols, img.rows}, isBlue).empty());
}

TEST(ReadCsvSeries, ReadsNamesAndValues) {
  // Ultralytics-style padding, a CRLF line ending and a trailing blank line.
  const fs::path p = tempFile("ok.csv",
                              "   epoch,  train/box_loss, metrics/mAP50\r\n"
                              "1, 1.5, 0.1\n"
                              "2,1.25,0.2\n"
                              "3, 1e0 ,nan\n"
                              "\n");
  std::vector<viz::Series> out;
  std::string err;
  ASSERT_TRUE(viz::readCsvSeries(p.string(), out, err)) << err;
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].name, "train/box_loss");
  EXPECT_EQ(out[1].name, "metrics/mAP50");
  for (const auto& s : out) EXPECT_EQ(s.x, (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(out[0].y, (std::vector<double>{1.5, 1.25, 1.0}));
  ASSERT_EQ(out[1].y.size(), 3u);
  EXPECT_DOUBLE_EQ(out[1].y[0], 0.1);
  EXPECT_DOUBLE_EQ(out[1].y[1], 0.2);
  EXPECT_TRUE(std::isnan(out[1].y[2]));
  // And it plots: two panels in a 5-column grid.
  const cv::Mat img = viz::plotGrid(out);
  EXPECT_EQ(img.cols, 5 * 320);
  EXPECT_EQ(img.rows, 240);
  fs::remove(p);
}

TEST(ReadCsvSeries, HeaderOnlyGivesEmptySeries) {
  const fs::path p = tempFile("header_only.csv", "epoch,a,b\n");
  std::vector<viz::Series> out;
  std::string err;
  ASSERT_TRUE(viz::readCsvSeries(p.string(), out, err)) << err;
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].name, "a");
  EXPECT_TRUE(out[0].x.empty());
  EXPECT_TRUE(out[0].y.empty());
  fs::remove(p);
}

TEST(ReadCsvSeries, WrongCellCountNamesFileAndLine) {
  const fs::path p = tempFile("short_row.csv", "epoch,a,b\n1,2,3\n2,3\n");
  std::vector<viz::Series> out{viz::Series{"keep", {1}, {1}}};
  std::string err;
  EXPECT_FALSE(viz::readCsvSeries(p.string(), out, err));
  EXPECT_NE(err.find(p.string() + ":3:"), std::string::npos) << err;
  EXPECT_NE(err.find("found 2"), std::string::npos) << err;
  ASSERT_EQ(out.size(), 1u);  // left unchanged
  EXPECT_EQ(out[0].name, "keep");
  fs::remove(p);
}

TEST(ReadCsvSeries, NonNumberNamesFileLineAndCell) {
  const fs::path p = tempFile("bad_cell.csv", "epoch,a,b\n1,abc,3\n");
  std::vector<viz::Series> out;
  std::string err;
  EXPECT_FALSE(viz::readCsvSeries(p.string(), out, err));
  EXPECT_NE(err.find(p.string() + ":2:"), std::string::npos) << err;
  EXPECT_NE(err.find("'abc'"), std::string::npos) << err;
  EXPECT_NE(err.find("'a'"), std::string::npos) << err;  // the column's name
  // Trailing garbage after a number and an empty cell are rejected too.
  const fs::path q = tempFile("bad_cell2.csv", "epoch,a\n1,2x\n");
  EXPECT_FALSE(viz::readCsvSeries(q.string(), out, err));
  EXPECT_NE(err.find(q.string() + ":2:"), std::string::npos) << err;
  const fs::path r = tempFile("empty_cell.csv", "epoch,a\n1,2\n2,\n");
  EXPECT_FALSE(viz::readCsvSeries(r.string(), out, err));
  EXPECT_NE(err.find(r.string() + ":3:"), std::string::npos) << err;
  EXPECT_TRUE(out.empty());
  fs::remove(p);
  fs::remove(q);
  fs::remove(r);
}

TEST(ReadCsvSeries, MissingOrEmptyFileFails) {
  std::vector<viz::Series> out;
  std::string err;
  const std::string missing = (fs::temp_directory_path() / "yk6d_test_viz_plot_does_not_exist.csv").string();
  EXPECT_FALSE(viz::readCsvSeries(missing, out, err));
  EXPECT_NE(err.find(missing), std::string::npos) << err;
  const fs::path p = tempFile("empty.csv", "\n\n");
  EXPECT_FALSE(viz::readCsvSeries(p.string(), out, err));
  EXPECT_NE(err.find(p.string()), std::string::npos) << err;
  fs::remove(p);
}
