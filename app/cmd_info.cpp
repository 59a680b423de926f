// yk6d info MODEL: what a model file holds, in metres.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "yk6d/model/assets.hpp"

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

}  // namespace

void registerInfo(CLI::App& app) {
  auto* cmd = app.add_subcommand("info", "Describe a model: counts, unit, 3D box and diameter (metres), symmetries");
  struct Opts {
    std::string model;
    std::string unit;
    bool json = false;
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
  cmd->callback([opts]() {
    if (!opts->network.empty()) {
      if (!opts->model.empty()) throw Failure("info: give a mesh (MODEL) or a network config (--model), not both");
      printNetworkInfo(opts->network, opts->imgsz, opts->nc, opts->json);
      return;
    }
    if (opts->model.empty()) throw Failure("info: MODEL (a mesh or bundled object name) or --model CFG is required");
    model::LoadOptions lo;
    if (!opts->unit.empty()) lo.unit = model::parseUnit(opts->unit);
    const model::Model m = model::loadModelByNameOrPath(opts->model, lo).take();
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
