// yk6d info MODEL: what a model file holds, in metres.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/model/symmetry_finder.hpp"

namespace yk6d::app {

namespace {

std::string symmetryText(const geometry::Symmetries& s) {
  if (s.empty()) return "none";
  std::string out;
  for (const auto& c : s.continuous) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "continuous about (%.3f, %.3f, %.3f)", c.axis.x(), c.axis.y(), c.axis.z());
    out += (out.empty() ? "" : "; ") + std::string(buf);
  }
  if (!s.discrete.empty()) out += (out.empty() ? "" : "; ") + std::to_string(s.discrete.size()) + " discrete";
  return out;
}

nlohmann::json symmetryJson(const geometry::Symmetries& s) {
  nlohmann::json j = nlohmann::json::object();
  j["continuous"] = nlohmann::json::array();
  for (const auto& c : s.continuous)
    j["continuous"].push_back({{"axis", {c.axis.x(), c.axis.y(), c.axis.z()}},
                               {"offset", {c.offset.x(), c.offset.y(), c.offset.z()}}});
  j["discrete"] = nlohmann::json::array();
  for (const auto& d : s.discrete) {
    nlohmann::json m = nlohmann::json::array();
    const Eigen::Matrix4d T = d.matrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m.push_back(T(r, c));
    j["discrete"].push_back(m);
  }
  return j;
}

std::string axisText(const model::AxisSymmetry& s) {
  if (s.continuous) return std::string("continuous about ") + s.axis;
  if (s.order == 2) return std::string("half turn about ") + s.axis;
  return std::to_string(s.order) + "-fold about " + s.axis + " (turns of " + std::to_string(360 / s.order) + " deg)";
}

std::string axesText(const std::vector<model::AxisSymmetry>& v) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : "; ") + axisText(s);
  return out.empty() ? "none" : out;
}

void printSymmetryReport(const model::Model& m, bool json) {
  const model::SymmetryFinderOptions o;
  const model::SymmetryReport r = model::findSymmetries(m, o);
  if (json) {
    nlohmann::json j;
    j["name"] = m.name;
    j["path"] = m.path;
    j["baseline"] = {{"mismatch", r.baseline_mismatch}, {"geometry", r.baseline_geometry}};
    j["turns"] = nlohmann::json::array();
    for (const auto& t : r.turns)
      j["turns"].push_back({{"axis", std::string(1, t.axis)}, {"angle_deg", t.angle_deg}, {"mismatch", t.mismatch}, {"geometry", t.geometry},
                            {"verdict", model::symmetryVerdictName(t.verdict)}});
    const auto axes = [](const std::vector<model::AxisSymmetry>& v) {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& s : v) a.push_back({{"axis", std::string(1, s.axis)}, {"continuous", s.continuous}, {"order", s.order}});
      return a;
    };
    j["exact"] = axes(r.exact);
    j["near"] = axes(r.near);
    j["models_json"] = nlohmann::json::parse("{" + r.models_json + "}");
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::printf("model      %s (%s)\n", m.name.c_str(), m.path.c_str());
  std::printf("measured   turns about the box axes through the box centre, on 2 x %d surface samples with their colour\n", o.samples);
  std::printf("baseline   %.2f%% of the surface without a match (no turn; match: within %.0f%% of the diameter and %.2f in colour)\n",
              100 * r.baseline_mismatch, 100 * o.match_distance, o.match_colour);
  std::printf("turn        no match (%%)   shape only (%% diam.)   verdict (exact: <= %.0f%% above the baseline, near: <= %.0f%%)\n",
              100 * o.exact_mismatch, 100 * o.near_mismatch);
  for (const auto& t : r.turns)
    std::printf("%c %5.0f deg  %8.2f      %8.2f              %s\n", t.axis, t.angle_deg, 100 * t.mismatch, 100 * t.geometry,
                model::symmetryVerdictName(t.verdict));
  std::printf("exact      %s\n", axesText(r.exact).c_str());
  std::printf("near       %s\n", axesText(r.near).c_str());
  std::printf("models.json  \"name\": \"%s\", %s\n", m.name.c_str(), r.models_json.c_str());
}

}  // namespace

void registerInfo(CLI::App& app) {
  auto* cmd = app.add_subcommand("info", "Describe a model: counts, unit, 3D box and diameter (metres), symmetries");
  struct Opts {
    std::string model;
    std::string unit;
    bool json = false;
    bool symmetry = false;  // --symmetry: measure the symmetries instead of describing the model
    std::string network;   // --model: a network config instead of a mesh
    int imgsz = 640;
    int nc = 1;
  };
  auto opts = std::make_shared<Opts>();
  cmd->add_option("MODEL", opts->model, "Mesh file (OBJ, PLY, STL, glTF/GLB, ...) or bundled object name");
  cmd->add_option("--model", opts->network, "Instead: a network config (yk6d11n, yk6d11s or a YAML): layers, parameters, GFLOPs");
  cmd->add_option("--imgsz", opts->imgsz, "With --model: input side for the GFLOPs")->capture_default_str();
  cmd->add_option("--nc", opts->nc, "With --model: number of classes (objects)")->capture_default_str();
  cmd->add_option("--unit", opts->unit, "Unit of the file's coordinates (default: asset metadata, else guessed)")
      ->check(CLI::IsMember({"mm", "cm", "m"}));
  cmd->add_flag("--json", opts->json, "Print JSON (lengths in metres)");
  cmd->add_flag("--symmetry", opts->symmetry,
                "Measure MODEL's exact and near symmetries (turns about its box axes, geometry and colour) and print the models.json entry");
  cmd->callback([opts]() {
    if (!opts->network.empty()) {
      if (!opts->model.empty()) throw Failure("info: give a mesh (MODEL) or a network config (--model), not both");
      printNetworkInfo(opts->network, opts->imgsz, opts->nc, opts->json);
      return;
    }
    if (opts->model.empty()) throw Failure("info: MODEL (a mesh or bundled object name) or --model CFG is required");
    model::LoadOptions lo;
    if (!opts->unit.empty()) lo.unit = model::parseUnit(opts->unit);
    lo.missing_textures_ok = opts->symmetry;  // as the generator loads it: a missing texture file leaves its diffuse colour
    const model::Model m = model::loadModelByNameOrPath(opts->model, lo).take();
    for (const auto& w : m.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
    if (opts->symmetry) {
      printSymmetryReport(m, opts->json);
      return;
    }
    const Eigen::Vector3d size = m.box.size();
    if (opts->json) {
      nlohmann::json j;
      j["name"] = m.name;
      j["path"] = m.path;
      j["vertices"] = m.unique_vertices;
      j["faces"] = m.mesh.triangleCount();
      j["unit"] = model::unitName(m.unit);
      j["unit_guessed"] = m.unit_guessed;
      j["bbox_min"] = {m.box.min.x(), m.box.min.y(), m.box.min.z()};
      j["bbox_max"] = {m.box.max.x(), m.box.max.y(), m.box.max.z()};
      j["size"] = {size.x(), size.y(), size.z()};
      j["diameter"] = m.diameter;
      j["textured"] = m.textured;
      j["vertex_colors"] = m.vertex_colors;
      j["materials"] = m.mesh.materials.size();
      j["recentre_offset"] = {m.recentre_offset.x(), m.recentre_offset.y(), m.recentre_offset.z()};
      j["symmetries"] = symmetryJson(m.symmetries);
      std::cout << j.dump(2) << "\n";
      return;
    }
    std::printf("model      %s (%s)\n", m.name.c_str(), m.path.c_str());
    std::printf("vertices   %zu distinct positions\n", m.unique_vertices);
    std::printf("faces      %zu triangles\n", m.mesh.triangleCount());
    std::printf("unit       %s%s\n", model::unitName(m.unit), m.unit_guessed ? " (guessed from the size; pass --unit)" : "");
    std::printf("bbox min   %+.6f %+.6f %+.6f m\n", m.box.min.x(), m.box.min.y(), m.box.min.z());
    std::printf("bbox max   %+.6f %+.6f %+.6f m\n", m.box.max.x(), m.box.max.y(), m.box.max.z());
    std::printf("size       %.6f x %.6f x %.6f m\n", size.x(), size.y(), size.z());
    std::printf("diameter   %.6f m\n", m.diameter);
    std::printf("textured   %s (%zu materials, %zu textures%s)\n", m.textured ? "yes" : "no", m.mesh.materials.size(),
                m.mesh.textures.size(), m.vertex_colors ? ", vertex colours" : "");
    std::printf("recentred  by %+.6f %+.6f %+.6f m (box centre in the file)\n", m.recentre_offset.x(),
                m.recentre_offset.y(), m.recentre_offset.z());
    std::printf("symmetries %s\n", symmetryText(m.symmetries).c_str());
  });
}

}  // namespace yk6d::app
