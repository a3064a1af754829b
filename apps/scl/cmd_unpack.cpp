// scl unpack PACK: lists a run pack (scl sweep --pack) or writes runs of it back as result files,
// byte for byte the files the sweep wrote before packing them.
#include <fmt/format.h>

#include <unistd.h>

#include <filesystem>

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "io/hdf5_writer.hpp"
#include "io/run_pack.hpp"
#include "shard_pack.hpp"

namespace scl::app {

void add_unpack_command(CLI::App& app, Globals& globals) {
  auto pack = std::make_shared<std::string>();
  auto seeds = std::make_shared<std::vector<std::uint64_t>>();
  auto out = std::make_shared<std::string>();
  auto all = std::make_shared<bool>(false);
  auto verify = std::make_shared<bool>(false);
  CLI::App* cmd = app.add_subcommand("unpack", "list a run pack (scl sweep --pack) or write its runs back as result files");
  cmd->footer("Examples: scl unpack sweep/safe_curriculum-pack.h5 (lists it)\n"
              "          scl unpack sweep/safe_curriculum-pack.h5 --seed 7 --out runs (writes runs/safe_curriculum-seed7.h5)\n"
              "          scl unpack sweep/safe_curriculum-pack.h5 --verify (checks every run's bytes and datasets)");
  cmd->add_option("pack", *pack, "the run pack, <name>-pack.h5")->required();
  cmd->add_option("--seed", *seeds, "seeds to write back (repeatable)");
  cmd->add_flag("--all", *all, "write back every run");
  cmd->add_option("--out", *out, "directory for the written files (default: the pack's directory)");
  cmd->add_flag("--verify", *verify,
                "check every run: its stored bytes against the index's sha256, its datasets against its "
                "data_sha256 (as scl sweep --resume does), its seed and config against the index");
  cmd->callback([=, &globals]() {
    namespace fs = std::filesystem;
    if (!io::is_pack(*pack)) throw InputError(*pack + ": not an scl run pack (a file written by scl sweep --pack)");
    io::RunPack p = [&] {
      try {
        return io::RunPack(*pack);
      } catch (const RunError& e) {
        throw InputError(e.what());
      }
    }();
    const fs::path dir = out->empty() ? fs::path(*pack).parent_path() : fs::path(*out);
    std::vector<const io::PackEntry*> chosen;
    if (*all) {
      for (const auto& e : p.entries()) chosen.push_back(&e);
    } else {
      for (std::uint64_t s : *seeds) {
        const io::PackEntry* e = p.find(s);
        if (e == nullptr) throw InputError(fmt::format("--seed {}: not in {}", s, *pack));
        chosen.push_back(e);
      }
    }
    if (*verify) {
      const std::vector<std::string> why = p.verify();
      int bad = 0;
      for (std::size_t i = 0; i < why.size(); ++i) {
        std::string w = why[i];
        if (w.empty()) {
          // The run's own datasets, through a temporary file (verify_result reads files).
          const fs::path tmp = fs::temp_directory_path() / fmt::format("scl-unpack-{}-{}.h5", ::getpid(), i);
          try {
            const auto image = p.image(p.entries()[i]);
            io::write_result_image(tmp.string(), image);
            w = io::verify_result(tmp.string());
            if (w.empty()) {
              const io::RunSummary summary = io::read_summary(tmp.string());
              if (summary.seed != p.entries()[i].seed)
                w = fmt::format("the file is of seed {}, the index says {}", summary.seed, p.entries()[i].seed);
              else if (summary.config_name != p.config_name())
                w = fmt::format("the file is of config '{}', the pack of '{}'", summary.config_name, p.config_name());
            }
            if (!w.empty()) w = fmt::format("seed {}: {}", p.entries()[i].seed, w);
          } catch (const std::exception& e) {
            w = e.what();
          }
          std::error_code ec;
          fs::remove(tmp, ec);
        }
        if (!w.empty()) {
          ++bad;
          eprint("{}: {}\n", *pack, w);
        }
      }
      fmt::print("{}: {} runs, {} damaged\n", *pack, why.size(), bad);
      if (bad > 0) globals.exit_code = kRunFailure;
      return;
    }
    if (chosen.empty()) {
      std::uint64_t stored = 0, images = 0;
      for (const auto& e : p.entries()) {
        stored += e.size;
        images += e.image_size;
      }
      fmt::print("{}: a run pack of '{}', {} runs, {} bytes of result files stored in {}\n", *pack, p.config_name(),
                 p.entries().size(), images, stored);
      if (!globals.quiet)
        for (const auto& e : p.entries()) fmt::print("  seed {}: {} bytes ({} stored)\n", e.seed, e.image_size, e.size);
      return;
    }
    io::ensure_writable((dir / "probe.h5").string());
    for (const io::PackEntry* e : chosen) {
      const fs::path file = dir / fmt::format("{}-seed{}.h5", p.config_name(), e->seed);
      check_output_file(file.string(), "");
      const auto image = p.image(*e);
      io::write_result_image(file.string(), image);
      if (!globals.quiet) fmt::print("wrote {}\n", file.string());
    }
  });
}

}  // namespace scl::app
