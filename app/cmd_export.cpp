// yk6d export: a checkpoint as ONNX (checked in OpenCV DNN against LibTorch) or as weights alone.
#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/export.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

void registerExport(CLI::App& app) {
  auto* cmd = app.add_subcommand("export", "Export a checkpoint for deployment: ONNX, up to the raw head outputs (docs/deploy.md), or pt: weights only");
  struct Opts {
    std::string weights, format = "onnx", out;
    int imgsz = 0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--weights", o->weights, "Checkpoint (weights/best.pt)")->required();
  cmd->add_option("--format", o->format, "onnx, or pt: the weights alone (a last.pt's EMA, as best.pt keeps them; no optimiser)")
      ->capture_default_str()
      ->check(CLI::IsMember({"onnx", "pt"}));
  cmd->add_option("--imgsz", o->imgsz, "Static input side (default: the training one)");
  cmd->add_option("--out", o->out, "Output file (default: the weights' path with .onnx, or NAME_weights.pt)");
  cmd->callback([o]() {
    if (o->format == "pt") {
      // Ultralytics' strip_optimizer: a checkpoint that fine-tuning and predict read, a quarter of last.pt.
      const trainer::CheckpointMeta meta = trainer::readCheckpointMeta(o->weights).take();
      trainer::Yk6dNet net(trainer::specOf(meta));
      const bool ema = trainer::loadWeights(o->weights, net, "ema").ok();
      if (!ema) trainer::loadWeights(o->weights, net, "model").take();
      const fs::path w(o->weights);
      const std::string out = o->out.empty() ? (w.parent_path() / (w.stem().string() + "_weights.pt")).string() : o->out;
      if (fs::weakly_canonical(out) == fs::weakly_canonical(w)) throw Failure(out + ": is the input; name another --out");
      trainer::saveCheckpoint(out, meta, net, nullptr, nullptr).take();
      std::printf("export: %s (%s weights of %s, epoch %d, %lld bytes)\n", out.c_str(), ema ? "EMA" : "raw", o->weights.c_str(), meta.epoch,
                  static_cast<long long>(fs::file_size(out)));
      return;
    }
    trainer::LoadedNet ln = trainer::loadNet(o->weights).take();
    const std::string out = o->out.empty() ? trainer::defaultOnnxPath(o->weights) : o->out;
    trainer::exportOnnx(ln, out, o->imgsz).take();
    if (ln.meta.rect)
      std::fprintf(stderr, "warning: %s: trained and calibrated on inputs padded to multiples of 32; the ONNX input is square "
                           "(imgsz x imgsz), so its scores, and the recorded threshold, may differ a little\n", out.c_str());
    // Read back through OpenCV DNN and compared with LibTorch on one input: an export that runs differently
    // is an error, not a file.
    const double max_diff = trainer::exportDifference(ln, out).take();
    if (!(max_diff < 1e-3)) {
      fs::remove(out);
      throw Failure(out + ": OpenCV DNN's outputs differ from LibTorch's by " + std::to_string(max_diff) + " of the largest (removed)");
    }
    std::printf("export: %s (imgsz %d, %lld bytes); OpenCV DNN matches LibTorch to %.2g of the largest output\n", out.c_str(), o->imgsz > 0 ? o->imgsz : ln.meta.imgsz,
                static_cast<long long>(fs::file_size(out)), max_diff);
  });
}

}  // namespace yk6d::app
