#include "experiment/run.hpp"

#include <algorithm>

namespace scl::experiment {

RunRecord run(const RunSpec& spec, const std::string& scl_version, const RunOptions& options) {
  RunRecord out;
  out.scl_version = scl_version;
  out.seed = spec.seed;
  out.config_name = spec.name;
  out.config_yaml = spec.resolved_yaml;
  Carry carry;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    StageContext ctx;
    ctx.seed = spec.seed;
    ctx.stage_index = static_cast<int>(i);
    ctx.previous = i > 0 ? &carry : nullptr;
    ctx.log = options.log;
    ctx.stop = options.stop;
    if (options.progress) {
      const int stage = static_cast<int>(i);
      ctx.progress = [&options, stage](std::int64_t done, std::int64_t total) {
        options.progress(stage, done, total);
      };
      ctx.progress_every = std::max<std::int64_t>(1, options.progress_every);
    }
    ctx.model_solve = options.model_solve;
    ctx.profile = options.profile;
    ctx.sink = options.sink;
    StageRecord rec = run_stage(spec.stages[i], ctx);
    carry = carry_from(rec, spec.stages[i].plant);
    const bool interrupted = options.stop != nullptr && options.stop->load();
    if (options.on_stage) options.on_stage(static_cast<int>(i), rec);
    out.stages.push_back(std::move(rec));
    if (interrupted) {
      out.complete = false;
      break;
    }
  }
  return out;
}

}  // namespace scl::experiment
