// iic batch: many runs, each `iic run` in its own folder, resumable and
// sharded (by --shard I/N, or by itself under a Slurm job array);
// iic batch collect DIR: one table and a montage of what is done.
#include <unistd.h>

#include <climits>
#include <iostream>

#include "batch/collect.h"
#include "batch/manifest.h"
#include "batch/runner.h"
#include "batch/shard.h"
#include "cli/commands.h"
#include "cli/common.h"
#include "io/error.h"
#include "io/interrupt.h"

namespace iic::cli {

namespace {

int cmd_batch_collect(int argc, char** argv) {
  cxxopts::Options o("iic batch collect", "One table (batch.csv, batch.json, batch.md) and montage.png of a batch folder.");
  o.add_options()("dir", "the batch folder", cxxopts::value<std::string>())("h,help", "show this help");
  o.parse_positional({"dir"});
  o.positional_help("DIR");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  if (!r.count("dir")) throw InputError("give the batch folder: iic batch collect DIR");
  const std::string dir = r["dir"].as<std::string>();
  const CollectSummary c = collect_batch(dir);
  std::cout << c.items << " items: " << c.done << " done, " << c.failed << " failed, " << c.pending << " pending\n"
            << "table: " << dir << "/batch.md (also batch.csv, batch.json), montage: " << dir << "/montage.png\n";
  return 0;
}

std::string this_executable() {
  char buf[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) throw RunError("cannot find the iic executable (/proc/self/exe)");
  return std::string(buf, size_t(n));
}

Manifest manifest_from_options(const cxxopts::ParseResult& r) {
  if (r.count("manifest") == r.count("inputs"))
    throw InputError("give either --manifest FILE or --inputs PATH_OR_GLOB... (see 'iic batch --help')");
  std::vector<std::string> sets = r.count("set") ? r["set"].as<std::vector<std::string>>() : std::vector<std::string>{};
  if (r.count("method")) {
    const std::string m = r["method"].as<std::string>();
    sets.push_back("reconstruct.methods=" + (m == "both" ? std::string("[hio, dip]") : "[" + m + "]"));
  }
  if (r.count("manifest")) {
    if (r.count("roi") || r.count("config"))
      throw InputError("--roi and --config go with --inputs; a manifest has its own base and roi");
    Manifest m = load_manifest(r["manifest"].as<std::string>());
    for (auto& it : m.items) it.sets.insert(it.sets.end(), sets.begin(), sets.end());  // after the manifest's own
    return m;
  }
  const YAML::Node base = r.count("config") ? Config::load(r["config"].as<std::string>()).node() : YAML::Node();
  return manifest_from_inputs(r["inputs"].as<std::vector<std::string>>(), r.count("roi") ? r["roi"].as<std::string>() : "",
                              sets, base);
}

// --dry-run's check of one item: its run file as its `iic run` would read
// it (the same settings), in this process; "" if it reads, else the error.
std::string check_item(const std::string& dir, const BatchItem& item) {
  const ItemSettings s = item_settings(dir, item);
  try {
    check_run_config(load_config(s.config, s.sets));
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

int cmd_batch(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "collect") {
    std::string prog = "iic batch collect";
    std::vector<char*> args(argv + 1, argv + argc);
    args[0] = prog.data();
    return cmd_batch_collect(int(args.size()), args.data());
  }
  cxxopts::Options o("iic batch", "Many runs, each `iic run` in DIR/items/NAME: resumable, sharded over a Slurm array.\n"
                                  "  iic batch --manifest FILE --out DIR | iic batch --inputs GLOB... --out DIR | iic batch collect DIR");
  o.add_options()("manifest", "the items (YAML: base, set, items; README)", cxxopts::value<std::string>())(
      "inputs", "autocorrelation files or globs, one item each (repeatable)", cxxopts::value<std::vector<std::string>>())(
      "roi", "with --inputs: x,y,w,h of every input", cxxopts::value<std::string>())(
      "set", "KEY=VALUE for every item, after the manifest's own (repeatable)", cxxopts::value<std::vector<std::string>>())(
      "method", "hio, dip, both or auto for every item", cxxopts::value<std::string>())(
      "config", "with --inputs: a base run file without a source", cxxopts::value<std::string>())(
      "out", "the batch folder", cxxopts::value<std::string>())(
      "shard", "run part I of N (0 <= I < N); default: the Slurm array task, else all", cxxopts::value<std::string>())(
      "wait", "wait for items another process is running (and run them if it stops without finishing)")(
      "dry-run", "list this shard's items, their status and whether their settings read (as iic run --check "
                 "reads them); writes the plan (items.json, base.yaml), runs no item");
  add_common_options(o, false);
  o.parse_positional({"inputs"});  // --inputs data/*.png, expanded by the shell, gives many
  o.show_positional_help();        // and --help lists it
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  if (!r.count("out")) throw InputError("--out DIR is required");
  const std::string dir = r["out"].as<std::string>();
  const Manifest m = manifest_from_options(r);
  const auto env = slurm_environment();
  BatchOptions opt;
  opt.iic = this_executable();
  opt.shard = r.count("shard") ? parse_shard(r["shard"].as<std::string>()) : shard_from_slurm(env).value_or(Shard{});
  if (r.count("threads")) opt.threads = r["threads"].as<int>();
  else opt.threads = slurm_cpus_per_task(env).value_or(0);
  if (opt.threads < 0) throw InputError("--threads: must be >= 1");
  opt.quiet = r.count("quiet") > 0;
  opt.wait = r.count("wait") > 0;
  if (r.count("dry-run")) {
    write_batch_plan(dir, m);
    int bad = 0;
    for (size_t k = 0; k < m.items.size(); ++k) {
      if (!opt.shard.contains(k)) continue;
      const std::string error = check_item(dir, m.items[k]);
      bad += !error.empty();
      std::cout << m.items[k].name << " " << status_name(item_status(dir, m.items[k]))
                << (error.empty() ? "" : ": SETTINGS DO NOT READ: " + error) << "\n";
    }
    return bad > 0 ? 2 : 0;
  }
  install_termination_handler();  // Slurm's SIGTERM (requeue, scancel): stop the item, release its claim
  write_batch_plan(dir, m);
  const BatchSummary s = run_batch(dir, m, opt);
  std::cout << "batch shard " << opt.shard.index << "/" << opt.shard.count << ": " << s.in_shard << " items, "
            << s.skipped_done << " already done, " << s.done << " done now, " << s.failed << " failed";
  if (s.refused) std::cout << " (" << s.refused << " refused: their folders are not iic's)";
  if (s.claimed_elsewhere) std::cout << ", " << s.claimed_elsewhere << " running in another process (--wait waits)";
  std::cout << (s.interrupted ? " (interrupted)" : "") << "; table: iic batch collect " << dir << "\n";
  if (s.interrupted) return terminated() ? 143 : 130;
  return s.failed > 0 ? 1 : 0;
}

}  // namespace iic::cli
