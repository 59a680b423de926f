#include "yk6d/trainer/training/sources.hpp"

#include <algorithm>
#include <numeric>
#include <optional>
#include <random>

#include "yk6d/core/thread_nice.hpp"
#include "yk6d/eval/evaluate.hpp"
#include "yk6d/generator/augment.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/generator/scene.hpp"
#include "yk6d/geometry/box_depth.hpp"

namespace yk6d::trainer {

std::vector<MixPart> openSources(const TrainConfig& cfg, const generator::GeneratorConfig& gen) {
  std::vector<MixPart> parts;
  std::shared_ptr<generator::Generator> stream;  // one generator, however often `stream` is listed
  for (const auto& spec : cfg.data) {
    MixPart part;
    part.weight = spec.weight;
    part.name = spec.text();
    if (spec.kind == "stream") {
      if (!stream)
        stream = std::make_shared<generator::Generator>(
            generator::Generator::create(cfg.stream_reuse > 1 ? withoutPhotometric(gen) : gen, static_cast<std::uint64_t>(cfg.seed)).take());
      part.stream = stream;
    } else {
      generator::BopSourceOptions o;
      o.objects = spec.objects.empty() ? cfg.objects : spec.objects;
      o.images = spec.images.empty() ? cfg.images : spec.images;
      o.visib_tolerance = gen.visib_tolerance;
      o.negatives = cfg.bop_negatives;
      part.bop = std::make_shared<const generator::BopSource>(generator::BopSource::open(spec.path, o).take());
    }
    parts.push_back(std::move(part));
  }
  return parts;
}

ObjectTable objectsOf(const std::vector<MixPart>& parts, const TrainConfig& cfg) {
  ObjectTable table;
  std::vector<int> ids = cfg.objects;
  if (ids.empty()) {
    for (const auto& p : parts) {
      const std::vector<int>& src_ids = p.stream ? p.stream->objIds() : p.bop->objIds();
      for (int id : src_ids)
        if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
    }
  }
  for (int id : ids) {
    std::optional<ObjectInfo> info;
    std::string from;
    for (const auto& p : parts) {
      ObjectInfo o;
      o.obj_id = id;
      if (p.stream) {
        const auto& gids = p.stream->objIds();
        const auto it = std::find(gids.begin(), gids.end(), id);
        if (it == gids.end()) continue;
        const auto& mdl = p.stream->targets()[static_cast<size_t>(it - gids.begin())];
        o.name = mdl.name;
        o.box = mdl.box;
        o.diameter = mdl.diameter;
        o.symmetries = cfg.sym_hints ? mdl.symmetries.merged(mdl.symmetry_hint) : mdl.symmetries;
        std::vector<Eigen::Vector3d> pts_model(mdl.mesh.positions.size());
        std::transform(mdl.mesh.positions.begin(), mdl.mesh.positions.end(), pts_model.begin(), [](const Eigen::Vector3f& v) { return v.cast<double>(); });
        o.support = geometry::supportPoints(pts_model);
      } else {
        const auto& bids = p.bop->objIds();
        if (std::find(bids.begin(), bids.end(), id) == bids.end()) continue;
        const auto& m = p.bop->model(id);
        char name[32];
        std::snprintf(name, sizeof name, "obj_%06d", id);
        o.name = name;
        o.box = m.box;
        o.diameter = m.diameter;
        o.symmetries = m.symmetries;
        o.support = eval::loadSupportPoints(p.bop->modelsDir(), id, m).take();
      }
      if (!info) {
        info = o;
        from = p.name;
      } else if ((info->box.min - o.box.min).norm() > 1e-3 || (info->box.max - o.box.max).norm() > 1e-3) {
        throw Failure("data: object " + std::to_string(id) + " has another 3D box in " + p.name + " than in " + from +
                      " (the sources must share its model)");
      }
    }
    if (!info) throw Failure("objects: no source has object " + std::to_string(id));
    if (cfg.names.count(id)) info->name = cfg.names.at(id);
    expandSymmetries(*info);
    table.objects.push_back(*info);
  }
  for (int id : cfg.symmetric) {
    const int c = table.classOf(id);
    if (c >= 0 && table.objects[static_cast<size_t>(c)].symmetries.empty())
      throw Failure("symmetric: object " + std::to_string(id) + " is listed as symmetric, but its model gives no symmetries (models_info.json)");
  }
  return table;
}

MixOptions mixOptions(const TrainConfig& cfg, const generator::GeneratorConfig& gen, const std::vector<MixPart>& parts) {
  MixOptions mo;
  mo.seed = static_cast<std::uint64_t>(cfg.seed);
  mo.train_images = cfg.train_images;
  mo.reuse = cfg.stream_reuse;
  mo.workers = std::max(1, cfg.workers);
  mo.ahead = std::max(32, 2 * cfg.batch);
  mo.augment = gen;
  mo.bg_replace = cfg.bg_replace;
  const bool any_bop = std::any_of(parts.begin(), parts.end(), [](const MixPart& p) { return p.bop != nullptr; });
  if (any_bop && cfg.bg_replace > 0)
    mo.photos = std::make_shared<generator::BackgroundPhotos>(
        generator::BackgroundPhotos::open(generator::backgroundsFolder(gen), static_cast<size_t>(gen.background_cache)).take());
  return mo;
}

std::vector<double> normaliseWeights(const std::vector<double>& w) {
  double given = 0;
  int unweighted = 0;
  for (double x : w) {
    if (x > 0) given += x;
    else ++unweighted;
  }
  std::vector<double> out(w.size(), 0.0);
  if (w.empty()) return out;
  const double left = unweighted == 0 ? 0.0 : (given == 0 ? 1.0 : std::max(0.0, 1.0 - given));
  const double total = given + left;
  for (size_t i = 0; i < w.size(); ++i) out[i] = (w[i] > 0 ? w[i] : left / unweighted) / total;
  return out;
}

generator::GeneratorConfig withoutPhotometric(const generator::GeneratorConfig& stream) {
  generator::GeneratorConfig c = stream;
  c.hsv_h = c.hsv_s = c.hsv_v = 0;
  c.blur_prob = 0;
  c.noise_std = 0;
  return c;
}

generator::GeneratorConfig heldOutConfig(const generator::GeneratorConfig& stream) {
  generator::GeneratorConfig vc = withoutPhotometric(stream);
  vc.inplane_rotation = 0;
  vc.zoom = 0;
  vc.background_procedural = 0;
  vc.distractor_primitives = 0;
  vc.decoys = 0;
  vc.distractor_assets.clear();
  if (vc.distractors.empty()) vc.distractors_per_image = 0;  // the pack was the only clutter
  return vc;
}

int sourceOfDraw(const std::vector<double>& shares, std::uint64_t seed, std::int64_t i) {
  const std::uint64_t h = generator::imageSeed(seed ^ 0x6d69785f736f7572ull, i);  // "mix_sour": its own stream
  const double u = static_cast<double>(h >> 11) * 0x1.0p-53;
  double c = 0;
  for (size_t k = 0; k < shares.size(); ++k) {
    c += shares[k];
    if (u < c) return static_cast<int>(k);
  }
  // Rounding at the top: the last source with a share.
  for (size_t k = shares.size(); k-- > 0;)
    if (shares[k] > 0) return static_cast<int>(k);
  return 0;
}

SampleMix::SampleMix(std::vector<MixPart> parts, std::int64_t first, MixOptions opts)
    : parts_(std::move(parts)), opts_(std::move(opts)), next_draw_(first) {
  std::vector<double> w;
  for (const auto& p : parts_) w.push_back(p.weight);
  shares_ = normaliseWeights(w);
  drawn_.assign(parts_.size(), 0);
  order_.resize(parts_.size());
  order_pass_.assign(parts_.size(), -1);
  // Replay the assignment up to `first`: each part continues where it was.
  for (std::int64_t i = 0; i < first; ++i) ++drawn_[static_cast<size_t>(sourceOfDraw(shares_, opts_.seed, i))];
  for (size_t k = 0; k < parts_.size(); ++k) {
    if (!parts_[k].stream) continue;
    if (opts_.train_images > 0) {
      std::vector<std::int64_t> idx(static_cast<size_t>(opts_.train_images));
      std::iota(idx.begin(), idx.end(), 0);
      auto r = parts_[k].stream->generate(idx);
      if (!r) throw Failure(r.error());
      fixed_ = std::move(r).take();
    } else if (opts_.reuse > 1) {
      if (opts_.share.world > 1)
        throw Failure("stream_reuse > 1 needs a single process (data-parallel ranks would each render every block)");
      pool_.resize(kReusePool);
      const std::int64_t block = drawn_[k] / (static_cast<std::int64_t>(kReusePool) * opts_.reuse);
      stream_ = std::make_unique<generator::Stream>(parts_[k].stream, block * kReusePool, -1, std::max(1, opts_.workers), 48);
    } else {
      const RankShare share = opts_.share;
      if (share.world <= 1) {
        stream_ = std::make_unique<generator::Stream>(parts_[k].stream, drawn_[k], -1, std::max(1, opts_.workers), 48);
      } else {
        // The stream's ordinals of this rank's draws: the same walk over the draws as topUp, on the producer thread.
        auto next_index = [shares = shares_, seed = opts_.seed, share, part = static_cast<int>(k), g = first, ordinal = drawn_[k]]() mutable {
          for (;;) {
            const std::int64_t draw = g++;
            if (sourceOfDraw(shares, seed, draw) != part) continue;
            const std::int64_t o = ordinal++;
            if (share.owns(draw)) return o;
          }
        };
        stream_ = std::make_unique<generator::Stream>(parts_[k].stream, std::move(next_index), -1, std::max(1, opts_.workers), 48);
      }
    }
  }
  bool loads = opts_.reuse > 1 && opts_.train_images == 0;  // reused renders are augmented on the loader threads
  for (const auto& p : parts_) loads = loads || p.bop != nullptr;
  for (int t = 0; loads && t < std::max(1, opts_.workers); ++t)
    loaders_.emplace_back([this] {
      if (opts_.augment.nice > 0) setThisThreadNice(opts_.augment.nice);
      for (;;) {
        std::packaged_task<Result<generator::Sample>()> task;
        {
          std::unique_lock<std::mutex> lock(mu_);
          cv_.wait(lock, [this] { return stop_ || !tasks_.empty(); });
          if (stop_) return;
          task = std::move(tasks_.front());
          tasks_.pop_front();
        }
        task();
      }
    });
}

SampleMix::~SampleMix() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
    tasks_.clear();  // their futures are dropped with slots_
  }
  cv_.notify_all();
  for (auto& t : loaders_) t.join();
}

size_t SampleMix::bopImage(int part, std::int64_t ordinal) {
  const auto& src = *parts_[static_cast<size_t>(part)].bop;
  const auto n = static_cast<std::int64_t>(src.size());
  const std::int64_t pass = ordinal / n;
  auto& order = order_[static_cast<size_t>(part)];
  if (order_pass_[static_cast<size_t>(part)] != pass) {
    order.resize(static_cast<size_t>(n));
    std::iota(order.begin(), order.end(), size_t{0});
    std::mt19937_64 rng(generator::imageSeed(opts_.seed + 0x9e37u * static_cast<std::uint64_t>(part + 1), pass));
    std::shuffle(order.begin(), order.end(), rng);
    order_pass_[static_cast<size_t>(part)] = pass;
  }
  return order[static_cast<size_t>(ordinal % n)];
}

void SampleMix::submit(Slot& s, std::function<Result<generator::Sample>()> load) {
  std::packaged_task<Result<generator::Sample>()> task([load = std::move(load)]() -> Result<generator::Sample> {
    try {
      return load();
    } catch (const std::exception& e) {
      return makeError(e.what());
    }
  });
  s.loading = task.get_future();
  {
    std::lock_guard<std::mutex> lock(mu_);
    tasks_.push_back(std::move(task));
  }
  cv_.notify_one();
}

std::shared_ptr<const generator::Sample> SampleMix::pooledRender(std::int64_t ordinal, int* use) {
  const std::int64_t per_block = static_cast<std::int64_t>(kReusePool) * opts_.reuse;
  const std::int64_t block = ordinal / per_block, in_block = ordinal % per_block;
  *use = static_cast<int>(in_block / kReusePool);
  const int slot = static_cast<int>(in_block % kReusePool);
  if (block != pool_block_) {
    // Every pass after the first visits all of a block's renders, so the stream stands at this block's first.
    pool_block_ = block;
    pool_filled_ = 0;
  }
  int render = slot;
  if (*use > 0) {
    const std::int64_t key = block * kMaxStreamReuse + *use;  // unique per pass while use < kMaxStreamReuse
    if (key != pass_key_) {
      pass_order_.resize(kReusePool);
      std::iota(pass_order_.begin(), pass_order_.end(), 0);
      std::mt19937_64 rng(generator::imageSeed(opts_.seed ^ 0x7061737365735f5full, key));  // "passes__"
      std::shuffle(pass_order_.begin(), pass_order_.end(), rng);
      pass_key_ = key;
    }
    render = pass_order_[static_cast<size_t>(slot)];
  }
  while (pool_filled_ <= render) {
    auto sample = stream_->next();
    if (!sample) throw Failure("generator stream ended");
    pool_[static_cast<size_t>(pool_filled_++)] = std::make_shared<const generator::Sample>(std::move(*sample));
  }
  return pool_[static_cast<size_t>(render)];
}

void SampleMix::topUp() {
  while (static_cast<int>(slots_.size()) < std::max(1, opts_.ahead)) {
    Slot s;
    const std::int64_t draw = next_draw_++;
    s.part = sourceOfDraw(shares_, opts_.seed, draw);
    s.ordinal = drawn_[static_cast<size_t>(s.part)]++;
    if (!opts_.share.owns(draw)) continue;  // another rank's
    const MixPart& p = parts_[static_cast<size_t>(s.part)];
    if (p.bop) {
      const size_t image = bopImage(s.part, s.ordinal);
      const std::uint64_t aug_seed = generator::imageSeed(opts_.seed + 0x51ed27u * static_cast<std::uint64_t>(s.part + 1), s.ordinal);
      submit(s, [bop = p.bop, image, aug_seed, aug = &opts_.augment, bg = opts_.bg_replace, photos = opts_.photos] {
        return bop->loadAugmented(image, aug_seed, *aug, bg, photos.get());
      });
    } else if (!pool_.empty()) {
      int use = 0;
      std::shared_ptr<const generator::Sample> render = pooledRender(s.ordinal, &use);
      const std::uint64_t aug_seed = generator::imageSeed(opts_.seed ^ 0x7265757365ull, s.ordinal);  // "reuse"
      submit(s, [render, use, aug_seed, aug = &opts_.augment]() -> Result<generator::Sample> {
        generator::Sample out = generator::deepCopy(*render);
        std::mt19937_64 rng(aug_seed);
        generator::AugmentDraw a = generator::drawAugment(*aug, rng);
        if (use == 0) {  // the render folded its own zoom and in-plane turn in
          a.zoom = 1;
          a.inplane_theta = 0;
        }
        generator::applyAugment(out, a, *aug);
        return out;
      });
    }
    slots_.push_back(std::move(s));
  }
}

generator::Sample SampleMix::next() {
  topUp();
  Slot s = std::move(slots_.front());
  slots_.pop_front();
  if (s.loading.valid()) {
    auto r = s.loading.get();
    if (!r) throw Failure(r.error());
    return std::move(r).take();
  }
  if (!fixed_.empty()) return fixed_[static_cast<size_t>(s.ordinal % static_cast<std::int64_t>(fixed_.size()))];
  auto sample = stream_->next();
  if (!sample) throw Failure("generator stream ended");
  return std::move(*sample);
}

}  // namespace yk6d::trainer
