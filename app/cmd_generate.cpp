// yk6d generate: a BOP dataset from the synthetic-data factory (resumable, shardable, deterministic).
#include <atomic>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "commands.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/file_lock.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/pipeline.hpp"
#include "yk6d/generator/shard.hpp"

namespace yk6d::app {

namespace fs = std::filesystem;

namespace {

std::atomic<bool> g_interrupted{false};
void onSignal(int) { g_interrupted = true; }

}  // namespace

void registerGenerate(CLI::App& app) {
  auto* cmd = app.add_subcommand("generate", "Generate a synthetic BOP dataset (resumable; shards merge by copying scene folders)");
  struct Opts {
    std::string config, out, shard = "0/1";
    std::int64_t count = 100;
    std::uint64_t seed = 0;
    int shards = 0;
    std::vector<std::string> overrides;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--config", o->config, "YAML config (defaults: configs/generate.yaml, compiled in)");
  cmd->add_option("--out", o->out, "Dataset folder")->required();
  cmd->add_option("--count", o->count, "Images in the whole dataset (all shards)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->seed, "Random seed")->capture_default_str();
  cmd->add_option("--shard", o->shard,
                  "I/N: write the scenes k with k % N == I; auto: I and N from a Slurm job array or a Kubernetes Indexed Job (docs/scale-out.md)")
      ->capture_default_str();
  cmd->add_option("--shards", o->shards, "N for --shard auto in a Kubernetes Indexed Job (its completions); elsewhere a check")
      ->check(CLI::PositiveNumber);
  cmd->add_option("overrides", o->overrides, "key=value config overrides");
  cmd->callback([o]() {
    const generator::Shard shard = generator::resolveShard(o->shard, o->shards).take();
    if (o->shard == "auto") std::fprintf(stderr, "generate: shard %d of %d (%s)\n", shard.index, shard.count, shard.source.c_str());
    const generator::GeneratorConfig cfg = generator::loadConfig(o->config, o->overrides).take();
    // The settings live beside the data: a rerun must use the same ones to resume.
    std::ostringstream settings;
    settings << "# yk6d generate settings; a rerun with the same ones resumes\ncount: " << o->count << "\nseed: " << o->seed
             << "\n" << generator::toYaml(cfg);
    const fs::path settings_path = fs::path(o->out) / "yk6d_generate.yaml";
    std::error_code ec;
    // One writer per folder: a whole run excludes every other; shards share the folder but not their shard.
    fs::create_directories(o->out, ec);
    if (ec) throw Failure(o->out + ": cannot create the dataset folder (" + ec.message() + ")");
    const std::string who = "yk6d generate --shard " + std::to_string(shard.index) + "/" + std::to_string(shard.count);
    const FileLock folder_lock = FileLock::acquire(fs::path(o->out) / ".yk6d_generate.lock",
                                                   shard.count == 1 ? FileLock::Mode::kExclusive : FileLock::Mode::kShared, who)
                                     .take();
    FileLock shard_lock;
    if (shard.count > 1)
      shard_lock = FileLock::acquire(fs::path(o->out) / (".yk6d_generate.shard-" + std::to_string(shard.index) + "-of-" +
                                                         std::to_string(shard.count) + ".lock"),
                                     FileLock::Mode::kExclusive, who)
                       .take();
    if (fs::exists(settings_path, ec)) {
      std::ifstream in(settings_path);
      std::stringstream prev;
      prev << in.rdbuf();
      if (prev.str() != settings.str())
        throw Failure(settings_path.string() + ": this folder was generated with other settings (count, seed or config); use another --out or the same arguments");
    }
    auto gen = std::make_shared<generator::Generator>(generator::Generator::create(cfg, o->seed).take());
    const generator::bop::Writer writer = gen->createWriter(o->out).take();
    // Shards may start together into one folder: a unique temporary name, then rename.
    writeTextAtomic(settings_path, settings.str()).take();

    const std::int64_t S = cfg.images_per_scene;
    const std::int64_t n_scenes = (o->count + S - 1) / S;
    // Temporaries a killed run left: with the lock held none is live, in the whole folder (a whole run) or in
    // this shard's scenes (other shards may be writing theirs, and the shared files beside them).
    int stale = 0;
    if (shard.count == 1) stale = removeAtomicTemps(o->out).take();
    else
      for (std::int64_t k = shard.index; k < n_scenes; k += shard.count)
        stale += removeAtomicTemps(fs::path(writer.splitDir()) / generator::bop::sceneDirName(static_cast<int>(k))).take();
    if (stale) std::fprintf(stderr, "resuming: removed %d temporary file(s) a killed run left\n", stale);
    std::vector<std::int64_t> pending;
    std::int64_t skipped = 0, in_shard = 0;
    for (std::int64_t k = shard.index; k < n_scenes; k += shard.count) {
      for (std::int64_t i = k * S; i < std::min(o->count, (k + 1) * S); ++i) {
        ++in_shard;
        if (writer.done(static_cast<int>(k), static_cast<int>(i % S))) ++skipped;
        else pending.push_back(i);
      }
    }
    if (skipped) std::fprintf(stderr, "resuming: %lld of %lld images of this shard already written\n", static_cast<long long>(skipped), static_cast<long long>(in_shard));
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    ProgressBar bar("generate", static_cast<std::int64_t>(pending.size()), "img");
    auto r = generator::runPipeline(*gen, pending, cfg.threads,
                                    [&](generator::Sample&& s) -> Result<bool> {
                                      auto w = writer.write(s);
                                      if (w) bar.tick();
                                      return w;
                                    },
                                    [] { return g_interrupted.load(); });
    bar.finish();
    if (!r) {
      if (g_interrupted) throw Failure(o->out + ": interrupted; rerun the same command to resume");
      throw Failure(r.error());
    }
    for (std::int64_t k = shard.index; k < n_scenes; k += shard.count)
      writer.closeScene(static_cast<int>(k), static_cast<int>(std::min(S, o->count - k * S))).take();
    const auto& st = gen->stats();
    std::printf("generated %zu images (%lld already there) in %s/%s on %s: %.1f img/s; %lld amodal renders, %lld invisible targets, "
                "%lld unreadable backgrounds skipped\n",
                pending.size(), static_cast<long long>(skipped), o->out.c_str(), cfg.split.c_str(), gen->deviceName().c_str(),
                pending.size() / std::max(1e-9, bar.elapsed()), static_cast<long long>(st.amodal_renders.load()),
                static_cast<long long>(st.invisible_targets.load()), static_cast<long long>(st.unreadable_backgrounds.load()));
    if (!pending.empty() && st.invisible_targets.load() == st.images.load() * gen->config().targets_per_image)
      throw Failure(o->out + ": no target was visible in any image; check the camera K, size and the depth range");
  });
}

}  // namespace yk6d::app
