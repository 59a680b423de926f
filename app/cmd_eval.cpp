// yk6d eval --results R.csv --data DIR: scores a BOP results CSV (any method's) against a BOP split.
#include <cstdio>
#include <fstream>

#include "commands.hpp"
#include "yk6d/trainer/evaluate.hpp"

namespace yk6d::app {

void registerEval(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Score pose estimates (BOP results CSV) on a BOP split: ADD(-S) 0.1d, 2D 5 px, 5 cm 5 deg");
  struct Opts {
    std::string results, data, split, json;
    double visib_min = 0.0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--results", o->results, "BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (R row-major, t in mm)")->required();
  cmd->add_option("--data", o->data, "BOP dataset folder (with models/)")->required();
  cmd->add_option("--split", o->split, "Split folder (default: the only one with scenes)");
  cmd->add_option("--visib-min", o->visib_min, "Skip GT instances with a smaller visib_fract")->capture_default_str();
  cmd->add_option("--json", o->json, "Also write the figures as JSON to this file");
  cmd->callback([o]() {
    const auto estimates = trainer::readBopResultsCsv(o->results).take();
    trainer::EvalOptions eo;
    eo.split = o->split;
    eo.visib_min = o->visib_min;
    const trainer::EvalReport r = trainer::evaluate(o->data, estimates, eo).take();
    std::fputs(trainer::formatReport(r).c_str(), stdout);
    if (!o->json.empty()) {
      std::ofstream out(o->json);
      out << trainer::reportJson(r);
      out.close();
      if (!out) throw Failure(o->json + ": cannot write");
    }
  });
}

}  // namespace yk6d::app
