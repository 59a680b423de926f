// yk6d board: a printable calibration board (PNG at its dpi) and the board.yaml that names it for the other commands.
#include <filesystem>

#include "commands.hpp"
#include "yk6d/calib/board.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/core/wxh.hpp"

namespace yk6d::app {

void registerBoard(CLI::App& app) {
  auto* cmd = app.add_subcommand("board", "Write a printable calibration board (PNG) and its board.yaml (docs/real-data.md)");
  struct Opts {
    std::string type = "charuco", squares = "7x5", dict = "DICT_5X5_100", out = "board.png";
    double square_mm = 40, marker_mm = 0, margin_mm = 10;
    int dpi = 300;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--type", o->type, "Board kind")->check(CLI::IsMember({"charuco", "chessboard"}))->capture_default_str();
  cmd->add_option("--squares", o->squares, "Squares across x down, CxR (a chessboard's inner corners are (C-1)x(R-1))")->capture_default_str();
  cmd->add_option("--square-mm", o->square_mm, "Side of one square, mm")->capture_default_str();
  cmd->add_option("--marker-mm", o->marker_mm, "ChArUco: side of one marker, mm (default 0.75 x the square)");
  cmd->add_option("--dict", o->dict, "ChArUco: OpenCV ArUco dictionary")->capture_default_str();
  cmd->add_option("--margin-mm", o->margin_mm, "White border around the grid, mm")->capture_default_str();
  cmd->add_option("--dpi", o->dpi, "Resolution of the PNG")->capture_default_str();
  cmd->add_option("--out", o->out, "The PNG; its .yaml (board.png: board.yaml) is written beside it")->capture_default_str();
  cmd->callback([o]() {
    const auto grid = parseWxH(o->squares);
    if (!grid) throw Failure("--squares '" + o->squares + "': expected CxR, for example 7x5");
    calib::BoardSpec b;
    b.squares_x = grid->first;
    b.squares_y = grid->second;
    b.type = o->type == "charuco" ? calib::BoardType::Charuco : calib::BoardType::Chessboard;
    b.square_m = o->square_mm / 1000.0;
    b.marker_m = b.type == calib::BoardType::Charuco ? (o->marker_mm > 0 ? o->marker_mm : 0.75 * o->square_mm) / 1000.0 : 0.0;
    b.dict = b.type == calib::BoardType::Charuco ? o->dict : "";
    b.margin_m = o->margin_mm / 1000.0;
    b.dpi = o->dpi;
    if (const std::string why = calib::validateBoard(b); !why.empty()) throw Failure("board: " + why);
    const std::filesystem::path png(o->out);
    std::error_code ec;
    if (!png.parent_path().empty()) std::filesystem::create_directories(png.parent_path(), ec);
    const std::string yaml = std::filesystem::path(png).replace_extension(".yaml").string();
    calib::writeBoardPng(b, png.string()).take();
    calib::writeBoardYaml(b, yaml).take();
    const calib::SheetLayout l = calib::sheetLayout(b);
    std::printf("board: %s (%d x %d px at %d dpi, %.1f x %.1f mm), %s; inline form %s\n", png.string().c_str(), l.size_px.width, l.size_px.height, b.dpi,
                l.size_px.width / l.px_per_m * 1e3, l.size_px.height / l.px_per_m * 1e3, yaml.c_str(), b.inlineForm().c_str());
    std::printf("print it at 100%% scale, then measure one square: if it is not %.2f mm, correct square_mm in %s\n", b.square_m * 1e3, yaml.c_str());
  });
}

}  // namespace yk6d::app
