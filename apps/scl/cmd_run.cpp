#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "embedded_configs.hpp"
#include "experiment/memory_estimate.hpp"
#include "experiment/run.hpp"
#include "io/hdf5_writer.hpp"
#include "scl/version.hpp"

namespace scl::app {

namespace {

struct RunArgs {
  std::string config;
  std::optional<std::uint64_t> seed;
  std::string out;
  std::vector<std::string> sets;
  std::string max_memory;
  std::string record;  ///< --record: "" (the config's, else full), full, summary, decimated:N
  std::string compress;  ///< --compress: "" (integers), integers, all, none
};

int run_command(const RunArgs& args, const Globals& globals) {
  spdlog::set_level(globals.quiet ? spdlog::level::err : spdlog::level::info);
  const experiment::RunSpec spec =
      load_spec(args.config, args.sets, args.seed, record_options(args.record, experiment::RecordSpec{}));
  check_memory(spec, memory_limit(args.max_memory));  // refuse before any work
  const io::StreamOptions stream_opts = stream_options(args.compress);
  const std::string out = args.out.empty() ? default_output_path(spec) : args.out;
  check_output_file(out, spec.source);
  io::ensure_writable(out);  // fail before the run, not after it
  check_disk(spec, out, 1);

  install_signal_handlers();
  // The series go to "<out>.tmp.<pid>" as the run goes, in space reserved now (the disk
  // estimate, checked above); the file is renamed to `out` only when complete or interrupted.
  io::ResultStream stream(out, experiment::estimate_run_disk(spec), stream_opts);
  Progress progress(!globals.quiet);
  experiment::RunOptions opts;
  opts.sink = &stream;
  opts.log = spdlog::default_logger_raw();
  opts.stop = &stop_flag();
  opts.progress = [&](int stage, std::int64_t done, std::int64_t total) {
    progress.update(stage, done, total, spec.stages[static_cast<std::size_t>(stage)].dt);
  };
  opts.on_stage = [&](int i, const experiment::StageRecord& rec) {
    progress.finish();
    if (!globals.quiet) eprint("{}\n", stage_summary(i, rec, &spec.stages[static_cast<std::size_t>(i)]));
  };
  const experiment::RunRecord record = experiment::run(spec, kVersion, opts);
  stream.commit(record);
  if (!record.complete) {
    eprint("scl: interrupted; partial result (marked incomplete) written to {}\n", out);
    return kInterrupted;
  }
  if (!globals.quiet) eprint("scl: wrote {}\n", out);
  return kOk;
}

}  // namespace

void add_run_command(CLI::App& app, Globals& globals) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "run an experiment (default: the built-in default experiment)");
  cmd->add_option("config", args->config,
                  "config file, or a built-in name such as msd/one_mass (default: the default experiment)");
  cmd->add_option("--seed", args->seed, "seed (overrides the config's)");
  cmd->add_option("--out", args->out, "result file (default results/<config name>/<UTC time>-seed<N>.h5)");
  cmd->add_option("--set", args->sets, "override a config value: yaml.path=value (repeatable)");
  cmd->add_option("--record", args->record,
                  "what the result file keeps of every stage, over the config's record: full (every "
                  "step), summary (metrics, final kernel, gain and model, update history; no per-step "
                  "series) or decimated:N (the per-step series every N-th step); default: the config's "
                  "record:, else full");
  cmd->add_option("--compress", args->compress, kCompressHelp);
  cmd->add_option("--max-memory", args->max_memory,
                  "refuse the run if its memory estimate exceeds this (e.g. 4G; default 2G, capped by ulimit -v/-d)");
  std::string footer =
      "Example: scl run msd/one_mass --seed 3 --out one_mass.h5\n"
      "Built-in configs (the files under configs/, built into scl; * the default experiment):\n";
  for (const auto& e : embedded_configs())
    footer += fmt::format("  {}{}\n", e.name, std::string(e.name) == default_config_name() ? " *" : "");
  footer += "Or a file: scl run my_plant.yaml (docs/config-reference.md has the schema).";
  cmd->footer(footer);
  cmd->callback([args, &globals]() { globals.exit_code = run_command(*args, globals); });
}

int run_default(const Globals& globals) { return run_command(RunArgs{}, globals); }

}  // namespace scl::app
