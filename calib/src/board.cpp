#include "yk6d/calib/board.hpp"

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <yaml-cpp/yaml.h>
#include <zlib.h>

#include <algorithm>
#include <set>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <tuple>
#include <sstream>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/wxh.hpp"

namespace yk6d::calib {
namespace fs = std::filesystem;

namespace {

const std::map<std::string, int>& dictionaries() {
  static const std::map<std::string, int> d = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
      {"DICT_5X5_50", cv::aruco::DICT_5X5_50},     {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
      {"DICT_5X5_250", cv::aruco::DICT_5X5_250},   {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
      {"DICT_7X7_50", cv::aruco::DICT_7X7_50},     {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
      {"DICT_7X7_250", cv::aruco::DICT_7X7_250},   {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  return d;
}

cv::Ptr<cv::aruco::CharucoBoard> charucoOf(const BoardSpec& b) {
  return cv::aruco::CharucoBoard::create(b.squares_x, b.squares_y, static_cast<float>(b.square_m), static_cast<float>(b.marker_m),
                                         cv::aruco::getPredefinedDictionary(dictionaries().at(b.dict)));
}

// Whole pixels per square at the board's dpi, so every square edge falls on a pixel edge.
int squarePixels(const BoardSpec& b) { return std::max(8, static_cast<int>(std::lround(b.square_m * b.dpi / 0.0254))); }
// The PNG's exact scale: the square's pixels over its length (dpi / 25.4 mm but for the rounding of the square).
double pixelsPerMetre(const BoardSpec& b) { return squarePixels(b) / b.square_m; }

std::string mm(double metres) {
  std::ostringstream s;
  s << std::round(metres * 1e6) / 1e3;  // to the micrometre
  return s.str();
}

// "7x5" -> (7, 5).
bool parseGrid(const std::string& s, int& x, int& y) {
  const auto grid = parseWxH(s);
  if (!grid || grid->first > 999 || grid->second > 999) return false;
  std::tie(x, y) = *grid;
  return true;
}

bool parseMm(const std::string& s, double& metres) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end || !std::isfinite(v)) return false;
  metres = v / 1000.0;
  return true;
}

Result<BoardSpec> parseInline(const std::string& spec) {
  std::vector<std::string> f;
  std::stringstream ss(spec);
  for (std::string part; std::getline(ss, part, ':');) f.push_back(part);
  BoardSpec b;
  const std::string usage = "expected chessboard:CxR:SQUARE_MM (inner corners) or charuco:CxR:SQUARE_MM:MARKER_MM:DICT, or a board.yaml";
  if (f.size() == 3 && f[0] == "chessboard") {
    b.type = BoardType::Chessboard;
    int cx = 0, cy = 0;
    if (!parseGrid(f[1], cx, cy) || !parseMm(f[2], b.square_m)) return makeError("board '" + spec + "'", usage);
    b.squares_x = cx + 1;
    b.squares_y = cy + 1;
    b.marker_m = 0;
    b.dict.clear();
  } else if (f.size() == 5 && f[0] == "charuco") {
    b.type = BoardType::Charuco;
    if (!parseGrid(f[1], b.squares_x, b.squares_y) || !parseMm(f[2], b.square_m) || !parseMm(f[3], b.marker_m))
      return makeError("board '" + spec + "'", usage);
    b.dict = f[4];
  } else {
    return makeError("board '" + spec + "'", usage);
  }
  if (const std::string why = validateBoard(b); !why.empty()) return makeError("board '" + spec + "'", why);
  return b;
}

Result<BoardSpec> parseYaml(const std::string& path) {
  BoardSpec b;
  try {
    const YAML::Node y = YAML::LoadFile(path);
    if (!y.IsMap()) return makeError(path, "not a board description (expected keys type, squares, square_mm, ...)");
    for (const auto& kv : y) {
      const std::string k = kv.first.as<std::string>();
      if (k != "type" && k != "squares" && k != "square_mm" && k != "marker_mm" && k != "dict" && k != "margin_mm" && k != "dpi")
        return makeError(path, "unknown key '" + k + "' (keys: type, squares, square_mm, marker_mm, dict, margin_mm, dpi)");
    }
    for (const char* k : {"type", "squares", "square_mm"})
      if (!y[k]) return makeError(path, std::string("missing key '") + k + "'");
    const std::string type = y["type"].as<std::string>();
    if (type != "chessboard" && type != "charuco") return makeError(path, "type must be chessboard or charuco (got '" + type + "')");
    b.type = type == "charuco" ? BoardType::Charuco : BoardType::Chessboard;
    const YAML::Node sq = y["squares"];
    if (!sq.IsSequence() || sq.size() != 2) return makeError(path, "squares must be [columns, rows]");
    b.squares_x = sq[0].as<int>();
    b.squares_y = sq[1].as<int>();
    b.square_m = y["square_mm"].as<double>() / 1000.0;
    if (b.type == BoardType::Charuco) {
      if (!y["marker_mm"] || !y["dict"]) return makeError(path, "a charuco board needs marker_mm and dict");
      b.marker_m = y["marker_mm"].as<double>() / 1000.0;
      b.dict = y["dict"].as<std::string>();
    } else {
      b.marker_m = 0;
      b.dict.clear();
    }
    if (y["margin_mm"]) b.margin_m = y["margin_mm"].as<double>() / 1000.0;
    if (y["dpi"]) b.dpi = y["dpi"].as<int>();
  } catch (const YAML::Exception& e) {
    return makeError(path, std::string("does not parse as a board description (") + e.what() + ")");
  }
  if (const std::string why = validateBoard(b); !why.empty()) return makeError(path, why);
  return b;
}

// PNG with a pHYs chunk (pixels per metre) after IHDR, so a printer keeps the scale.
std::vector<unsigned char> pngWithResolution(const cv::Mat& img, double px_per_m) {
  std::vector<unsigned char> png;
  cv::imencode(".png", img, png);
  const auto ppm = static_cast<std::uint32_t>(std::lround(px_per_m));
  std::vector<unsigned char> chunk = {0, 0, 0, 9, 'p', 'H', 'Y', 's'};
  for (int k = 0; k < 2; ++k)
    for (int s = 24; s >= 0; s -= 8) chunk.push_back(static_cast<unsigned char>(ppm >> s));
  chunk.push_back(1);  // unit: metre
  const uLong crc = crc32(crc32(0L, Z_NULL, 0), chunk.data() + 4, static_cast<uInt>(chunk.size() - 4));
  for (int s = 24; s >= 0; s -= 8) chunk.push_back(static_cast<unsigned char>(crc >> s));
  const size_t after_ihdr = 8 + 8 + 13 + 4;  // signature, IHDR's length+type, its data, its CRC
  png.insert(png.begin() + static_cast<std::ptrdiff_t>(after_ihdr), chunk.begin(), chunk.end());
  return png;
}

}  // namespace

Eigen::Vector3d BoardSpec::corner(int id) const {
  const int i = id % innerX(), j = id / innerX();
  return {(i + 1) * square_m, (j + 1) * square_m, 0.0};
}

std::string BoardSpec::inlineForm() const {
  if (type == BoardType::Chessboard) return "chessboard:" + std::to_string(innerX()) + "x" + std::to_string(innerY()) + ":" + mm(square_m);
  return "charuco:" + std::to_string(squares_x) + "x" + std::to_string(squares_y) + ":" + mm(square_m) + ":" + mm(marker_m) + ":" + dict;
}

std::string validateBoard(const BoardSpec& b) {
  if (b.squares_x < 3 || b.squares_y < 3 || b.squares_x > 100 || b.squares_y > 100) return "squares must be 3..100 in each direction";
  if (!(b.square_m >= 1e-3 && b.square_m <= 1.0)) return "square must be 1..1000 mm";
  if (!(b.margin_m >= 0 && b.margin_m <= 1.0)) return "margin must be 0..1000 mm";
  if (b.dpi < 30 || b.dpi > 2400) return "dpi must be 30..2400";
  if (b.type == BoardType::Charuco) {
    if (!dictionaries().count(b.dict)) return "unknown ArUco dictionary '" + b.dict + "' (for example DICT_4X4_50, DICT_5X5_100, DICT_6X6_250)";
    if (!(b.marker_m > 0 && b.marker_m < b.square_m)) return "the marker must be smaller than the square";
    const int markers = (b.squares_x * b.squares_y) / 2;
    const int have = cv::aruco::getPredefinedDictionary(dictionaries().at(b.dict))->bytesList.rows;
    if (markers > have) return b.dict + " holds " + std::to_string(have) + " markers; the board needs " + std::to_string(markers);
  }
  // The sheet must be printable at its dpi without an absurd image.
  const double side_px = (std::max(b.squares_x, b.squares_y) * b.square_m + 2 * b.margin_m) * b.dpi / 0.0254;
  if (side_px > 30000) return "the sheet would be " + std::to_string(static_cast<long>(side_px)) + " pixels wide at " + std::to_string(b.dpi) + " dpi";
  return "";
}

Result<BoardSpec> parseBoard(const std::string& spec) {
  std::error_code ec;
  if (fs::is_regular_file(spec, ec)) return parseYaml(spec);
  if (spec.rfind("chessboard:", 0) == 0 || spec.rfind("charuco:", 0) == 0) return parseInline(spec);
  return makeError(spec, "no such board file, and not an inline board (chessboard:9x6:25 or charuco:7x5:40:30:DICT_5X5_100)");
}

Result<bool> writeBoardYaml(const BoardSpec& b, const std::string& path) {
  std::ostringstream y;
  y << "# A yk6d calibration board (`yk6d board`); every command takes this file as --board. Lengths in mm, as printed.\n"
    << "type: " << (b.type == BoardType::Charuco ? "charuco" : "chessboard") << "  # chessboard | charuco\n"
    << "squares: [" << b.squares_x << ", " << b.squares_y << "]  # squares across the sheet (columns) and down it (rows)\n"
    << "square_mm: " << mm(b.square_m) << "  # side of one square; measure the print and correct this if the printer scaled it\n";
  if (b.type == BoardType::Charuco)
    y << "marker_mm: " << mm(b.marker_m) << "  # side of one ArUco marker\n"
      << "dict: " << b.dict << "  # OpenCV's ArUco dictionary\n";
  y << "margin_mm: " << mm(b.margin_m) << "  # white border around the grid\n"
    << "dpi: " << b.dpi << "  # resolution of the PNG\n";
  return writeTextAtomic(path, y.str());
}

SheetLayout sheetLayout(const BoardSpec& b) {
  SheetLayout l;
  l.square_px = squarePixels(b);
  l.px_per_m = pixelsPerMetre(b);
  l.margin_px = static_cast<int>(std::lround(b.margin_m * l.px_per_m));
  l.size_px = cv::Size(b.squares_x * l.square_px + 2 * l.margin_px, b.squares_y * l.square_px + 2 * l.margin_px);
  return l;
}

cv::Mat drawBoard(const BoardSpec& b) {
  const SheetLayout l = sheetLayout(b);
  const int sq = l.square_px, margin = l.margin_px;
  const cv::Size size = l.size_px;
  cv::Mat img;
  if (b.type == BoardType::Charuco) {
    charucoOf(b)->draw(size, img, margin, /*borderBits=*/1);
  } else {
    img = cv::Mat(size, CV_8U, cv::Scalar(255));
    for (int j = 0; j < b.squares_y; ++j)
      for (int i = 0; i < b.squares_x; ++i)
        if ((i + j) % 2 == 0) img(cv::Rect(margin + i * sq, margin + j * sq, sq, sq)) = 0;  // top-left square black
  }
  return img;
}

model::Mesh sheetMesh(const BoardSpec& b) {
  const SheetLayout l = sheetLayout(b);
  const cv::Mat grey = drawBoard(b);
  model::Mesh m;
  const float o = static_cast<float>(-l.originOffsetM());
  const float w = static_cast<float>(l.size_px.width / l.px_per_m), h = static_cast<float>(l.size_px.height / l.px_per_m);
  m.positions = {{o, o, 0}, {o + w, o, 0}, {o + w, o + h, 0}, {o, o + h, 0}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};  // (0, 0): the image's top-left
  m.normals.assign(4, Eigen::Vector3f(0, 0, -1));
  m.colors.assign(4, Eigen::Vector4f::Ones());
  m.indices = {0, 1, 2, 0, 2, 3};
  model::Texture t;
  t.width = grey.cols;
  t.height = grey.rows;
  t.source = "<board " + b.inlineForm() + ">";
  t.rgba.resize(static_cast<size_t>(grey.total()) * 4);
  for (size_t p = 0; p < grey.total(); ++p) {
    for (int ch = 0; ch < 3; ++ch) t.rgba[4 * p + ch] = grey.data[p];
    t.rgba[4 * p + 3] = 255;
  }
  m.textures.push_back(std::move(t));
  model::Material mat;
  mat.name = "board";
  mat.diffuse = Eigen::Vector3f::Ones();
  mat.specular = Eigen::Vector3f::Constant(0.05f);
  mat.texture = 0;
  m.materials.push_back(mat);
  m.submeshes.push_back({0, 6, 0});
  return m;
}

Result<bool> writeBoardPng(const BoardSpec& b, const std::string& path) {
  const std::vector<unsigned char> png = pngWithResolution(drawBoard(b), pixelsPerMetre(b));
  return writeFileAtomic(path, png.data(), png.size());
}

bool BoardDetection::spansAPlane(const BoardSpec& b) const {
  std::set<int> rows, cols;
  for (int id : ids) {
    rows.insert(id / b.innerX());
    cols.insert(id % b.innerX());
  }
  return rows.size() >= 2 && cols.size() >= 2;
}

std::vector<cv::Point3f> BoardDetection::objectPoints(const BoardSpec& b) const {
  std::vector<cv::Point3f> out;
  for (int id : ids) {
    const Eigen::Vector3d p = b.corner(id);
    out.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  }
  return out;
}

BoardDetection detectBoard(const BoardSpec& b, const cv::Mat& image) {
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  BoardDetection det;
  if (b.type == BoardType::Chessboard) {
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(gray, cv::Size(b.innerX(), b.innerY()), corners,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK))
      return det;
    // The window: a quarter of the smallest spacing between neighbouring corners, 2..11 px.
    double spacing = 1e9;
    for (int j = 0; j < b.innerY(); ++j)
      for (int i = 0; i + 1 < b.innerX(); ++i)
        spacing = std::min(spacing, cv::norm(corners[j * b.innerX() + i + 1] - corners[j * b.innerX() + i]));
    const int win = std::clamp(static_cast<int>(spacing / 4), 2, 11);
    cv::cornerSubPix(gray, corners, cv::Size(win, win), cv::Size(-1, -1), cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 100, 1e-3));
    det.image_px = corners;
    for (int k = 0; k < b.cornerCount(); ++k) det.ids.push_back(k);
    return det;
  }
  const auto board = charucoOf(b);
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(gray, board->dictionary, marker_corners, marker_ids);
  det.markers = static_cast<int>(marker_ids.size());
  if (marker_ids.empty()) return det;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, board, corners, ids);
  if (corners.empty()) return det;
  // OpenCV 4.6's interpolation leaves its corners half a pixel off on sharp prints (measured on drawBoard's own
  // image: 60.0 for an edge at 59.5); cornerSubPix again. Its window must stay inside the white gap between the
  // corner and the nearest marker ((square - marker) / 2 on each side): a marker edge inside the window pulls the
  // corner toward it, which bent fx by up to 0.7% on tilted renders.
  double side = 1e9;
  for (const auto& mc : marker_corners)
    for (int k = 0; k < 4; ++k) side = std::min(side, cv::norm(mc[k] - mc[(k + 1) % 4]));
  const double gap_px = side * (b.square_m - b.marker_m) / (2 * b.marker_m);
  const int win = std::clamp(static_cast<int>(0.8 * gap_px), 2, 11);
  cv::cornerSubPix(gray, corners, cv::Size(win, win), cv::Size(-1, -1), cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 100, 1e-3));
  det.image_px = corners;
  det.ids = ids;
  return det;
}

}  // namespace yk6d::calib
