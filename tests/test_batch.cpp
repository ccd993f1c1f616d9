// iic batch: manifests and globs, shards that partition the items, failures
// recorded among good items, resume after SIGKILL, collect on partial and
// complete sets.
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <fftw3.h>
#include <nlohmann/json.hpp>

#include "batch/claim.h"
#include "batch/item_folder.h"
#include "batch/manifest.h"
#include "batch/runner.h"
#include "io/natural_sort.h"
#include "batch/shard.h"
#include "io/error.h"
#include "io/image_io.h"
#include "physics/autocorr.h"
#include "physics/glyphs.h"
#include "test_util.h"

using namespace iic;
using iic::test::TempDir;
namespace fs = std::filesystem;

namespace {

// Exit status of `iic ARGS`; its output in *out.
int run_iic(const std::string& args, std::string* out = nullptr) {
  const auto r = iic::test::run_iic(args);
  if (out) *out = r.out;
  return r.code;
}

// A small glyph's exact autocorrelation, written as a TIFF.
std::string autocorr_file(const TempDir& d, const std::string& glyph, int size) {
  const std::string path = d / (glyph + ".tiff");
  write_tiff_f32(path, autocorrelation(render_glyph(glyph, size)));
  return path;
}

std::string write(const TempDir& d, const std::string& name, const std::string& body) {
  iic::test::write_file(d / name, body);
  return d / name;
}

nlohmann::json read_json(const std::string& path) { return nlohmann::json::parse(iic::test::read_file(path)); }

}  // namespace

TEST(Batch, NaturalOrderAndGlobs) {
  EXPECT_TRUE(natural_less("frame2.tif", "frame10.tif"));
  EXPECT_FALSE(natural_less("frame10.tif", "frame2.tif"));
  EXPECT_TRUE(natural_less("a9", "b1"));
  EXPECT_TRUE(natural_less("x_n2_p5", "x_n2_p25"));
  EXPECT_TRUE(natural_less("f", "f1"));
  EXPECT_FALSE(natural_less("f1", "f1"));
  TempDir d;
  for (const char* n : {"f10.png", "f2.png", "f1.png", "g.txt"}) iic::test::write_file(d / n, "x");
  EXPECT_EQ(expand_glob(d / "f*.png"), (std::vector<std::string>{d / "f1.png", d / "f2.png", d / "f10.png"}));
  EXPECT_EQ(expand_glob(d / "plain.png"), std::vector<std::string>{d / "plain.png"});  // no wildcard: as given
  EXPECT_THROW(expand_glob(d / "none*.png"), InputError);
}

TEST(Batch, ShardsPartitionTheItemsExactly) {
  const size_t items = 11;
  for (int n = 1; n <= 7; ++n) {
    std::vector<int> owners(items, 0);
    for (int i = 0; i < n; ++i) {
      const Shard s = parse_shard(std::to_string(i) + "/" + std::to_string(n));
      for (size_t k = 0; k < items; ++k) owners[k] += s.contains(k) ? 1 : 0;
    }
    for (size_t k = 0; k < items; ++k) EXPECT_EQ(owners[k], 1) << "item " << k << " of " << n << " shards";
  }
  for (const char* bad : {"3/3", "-1/2", "1", "a/b", "0/0", "1/2x"}) EXPECT_THROW(parse_shard(bad), InputError) << bad;
  // A Slurm array 1-4 (min 1): task 3 is shard 2 of 4; outside an array, none.
  const auto s = shard_from_slurm({{"SLURM_ARRAY_TASK_ID", "3"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_MIN", "1"}});
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->index, 2);
  EXPECT_EQ(s->count, 4);
  EXPECT_FALSE(shard_from_slurm({}).has_value());
  EXPECT_EQ(slurm_cpus_per_task({{"SLURM_CPUS_PER_TASK", "8"}}).value_or(0), 8);
}

TEST(Batch, ShardsOfTheCliListEveryItemOnce) {
  TempDir d;
  for (int k = 1; k <= 7; ++k) iic::test::write_file(d / ("a" + std::to_string(k) + ".tiff"), "x");
  for (int n : {1, 3, 7}) {  // each call starts LibTorch: a few of the counts
    std::multiset<std::string> seen;
    for (int i = 0; i < n; ++i) {
      std::string out;
      ASSERT_EQ(run_iic("batch --inputs '" + d / "a*.tiff" + "' --out " + (d / "b") + " --dry-run --shard " +
                            std::to_string(i) + "/" + std::to_string(n),
                        &out),
                0)
          << out;
      std::istringstream lines(out);
      for (std::string name, status; lines >> name >> status;) seen.insert(name);
    }
    EXPECT_EQ(seen.size(), 7u) << n << " shards";
    for (int k = 1; k <= 7; ++k) EXPECT_EQ(seen.count("a" + std::to_string(k)), 1u) << n << " shards";
  }
}

TEST(Batch, ManifestErrorsNameTheFileAndTheItem) {
  TempDir d;
  const std::string two = write(d, "two.yaml", "items:\n  - autocorr: a.tiff\n    frames: [b.tiff]\n");
  try {
    load_manifest(two);
    FAIL() << "two sources accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("two.yaml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("items[0]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_manifest(write(d, "typo.yaml", "items:\n  - autocor: a.tiff\n")), InputError);
  EXPECT_THROW(load_manifest(write(d, "empty.yaml", "items: []\n")), InputError);
  EXPECT_THROW(load_manifest(d / "missing.yaml"), InputError);
  // Relative paths are the manifest's; a second item of the same name gets a suffix.
  const Manifest m = load_manifest(write(d, "ok.yaml", "set: [dip.seed=1]\nitems:\n  - autocorr: x/F.tiff\n  - autocorr: y/F.tiff\n    set: [dip.lr=0.001]\n"));
  ASSERT_EQ(m.items.size(), 2u);
  EXPECT_EQ(m.items[0].inputs.front(), d / "x/F.tiff");
  EXPECT_EQ(m.items[1].name, "F-2");
  EXPECT_EQ(m.items[1].sets, (std::vector<std::string>{"dip.seed=1", "dip.lr=0.001"}));
}

TEST(Batch, AFailingItemIsRecordedAndTheOthersRunThenCollect) {
  TempDir d;
  const std::string a = autocorr_file(d, "latin-F", 16), b = autocorr_file(d, "cjk-wang", 16);
  const std::string manifest = write(d, "m.yaml",
                                     "set: ['reconstruct.methods=[hio]', hio.iterations=50, hio.starts=1]\nitems:\n"
                                     "  - autocorr: " + a + "\n  - autocorr: missing.tiff\n  - autocorr: " + b + "\n");
  const std::string out = d / "batch";
  std::string log;
  EXPECT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet", &log), 1) << log;
  EXPECT_TRUE(fs::exists(out + "/items/latin-F/summary.json"));
  EXPECT_TRUE(fs::exists(out + "/items/cjk-wang/summary.json"));
  EXPECT_FALSE(fs::exists(out + "/items/missing/summary.json"));
  // --quiet drops the progress, not the reason an item failed.
  EXPECT_NE(log.find("missing FAILED (exit 2): iic run: error: "), std::string::npos) << log;
  const auto failed = read_json(out + "/items/missing/failed.json");
  EXPECT_EQ(failed["exit_status"], 2);
  EXPECT_NE(failed["error"].get<std::string>().find("missing.tiff"), std::string::npos) << failed.dump();
  ASSERT_EQ(run_iic("batch collect " + out, &log), 0) << log;
  const auto table = read_json(out + "/batch.json");
  EXPECT_EQ(table["items"], 3);
  EXPECT_EQ(table["done"], 2);
  EXPECT_EQ(table["failed"], 1);
  EXPECT_EQ(table["rows"][1]["status"], "failed");
  EXPECT_TRUE(table["rows"][0]["methods"]["hio"]["data_error"].is_number());
  EXPECT_TRUE(fs::exists(out + "/batch.csv") && fs::exists(out + "/batch.md") && fs::exists(out + "/montage.png"));
  // The montage: a row per done item, its name's column and one per method
  // (128 px tiles, 6 px of margin each), titles above.
  const cv::Mat montage = cv::imread(out + "/montage.png");
  EXPECT_EQ(montage.cols, 2 * (128 + 6));
  EXPECT_GT(montage.rows, 2 * (128 + 25));
  // A rerun leaves the done items alone and tries the failed one again.
  const auto before = fs::last_write_time(out + "/items/latin-F/summary.json");
  EXPECT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet", &log), 1) << log;
  EXPECT_EQ(fs::last_write_time(out + "/items/latin-F/summary.json"), before);
  EXPECT_NE(log.find("2 already done"), std::string::npos) << log;
}

TEST(Batch, ADryRunReadsEveryItemsSettingsAndNamesTheOneThatDoesNot) {
  TempDir d;
  const std::string a = autocorr_file(d, "latin-F", 16);
  const std::string manifest = write(d, "m.yaml",
                                     "items:\n  - autocorr: " + a + "\n    name: good\n  - autocorr: " + a +
                                         "\n    name: typo\n    set: [dip.itrations=5]\n  - autocorr: " + a +
                                         "\n    name: negative\n    set: [hio.beta=-1]\n  - autocorr: " + d / "gone.tiff" +
                                         "\n    name: gone\n");
  const std::string out = d / "batch";
  std::string log;
  EXPECT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --dry-run", &log), 2) << log;
  std::map<std::string, std::string> line;
  std::istringstream lines(log);
  for (std::string l; std::getline(lines, l);) line[l.substr(0, l.find(' '))] = l;
  EXPECT_EQ(line["good"], "good pending") << log;
  EXPECT_NE(line["typo"].find("--set 'dip.itrations=5'): unknown key 'dip.itrations'; did you mean 'iterations'?"),
            std::string::npos) << log;
  EXPECT_NE(line["negative"].find("(from --set 'hio.beta=-1'): key 'hio.beta': must be in (0, 2]"), std::string::npos) << log;
  EXPECT_NE(line["gone"].find("no such file: " + d / "gone.tiff"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(out + "/items/good/summary.json"));  // nothing ran
  // iic run --check alone: the bundled default scene reads.
  EXPECT_EQ(run_iic("run --check", &log), 0) << log;
  EXPECT_NE(log.find("default.yaml: ok"), std::string::npos) << log;
}

TEST(Batch, ResumesAfterSigkillWithNothingHalfDoneLookingDone) {
  TempDir d;
  std::string items;
  for (const char* g : {"latin-F", "cjk-wang", "greek-lambda"}) items += "  - autocorr: " + autocorr_file(d, g, 16) + "\n";
  const std::string manifest =
      write(d, "m.yaml", "set: ['reconstruct.methods=[dip]', dip.iterations=400, dip.patience=0, dip.polish_iterations=0]\nitems:\n" + items);
  const std::string out = d / "batch";
  const pid_t pid = fork();
  if (pid == 0) {
    execl(IIC_BINARY, IIC_BINARY, "batch", "--manifest", manifest.c_str(), "--out", out.c_str(), "--threads", "1",
          "--quiet", static_cast<char*>(nullptr));
    _exit(127);
  }
  ASSERT_GT(pid, 0);
  // Kill the batch mid-item: once the first item is done and the second has started.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(240);
  while (!(fs::exists(out + "/items/latin-F/summary.json") && fs::exists(out + "/items/cjk-wang/log.txt")) &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_EQ(kill(pid, SIGKILL), 0);
  int st = 0;
  waitpid(pid, &st, 0);
  // The item's own process dies with the batch: nothing finishes it later.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  EXPECT_FALSE(fs::exists(out + "/items/cjk-wang/summary.json"));
  EXPECT_FALSE(fs::exists(out + "/items/greek-lambda/summary.json"));
  std::string log;
  ASSERT_EQ(run_iic("batch collect " + out, &log), 0) << log;
  auto table = read_json(out + "/batch.json");
  EXPECT_EQ(table["done"], 1);
  EXPECT_EQ(table["pending"], 2);
  // The rerun does the other two and leaves the first alone.
  const auto before = fs::last_write_time(out + "/items/latin-F/summary.json");
  ASSERT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet", &log), 0) << log;
  EXPECT_EQ(fs::last_write_time(out + "/items/latin-F/summary.json"), before);
  ASSERT_EQ(run_iic("batch collect " + out, &log), 0) << log;
  table = read_json(out + "/batch.json");
  EXPECT_EQ(table["done"], 3);
  EXPECT_EQ(table["pending"], 0);
}

// ---- Names and folders: a batch never writes outside DIR/items, never deletes what it did not write.

TEST(BatchSafety, ManifestNamesThatLeaveTheFolderAreErrorsNamingTheLine) {
  TempDir d;
  const std::string long_name(201, 'x');
  for (const std::string& bad : std::vector<std::string>{"../../victim", "a/b", ".hidden", "..", std::string("ctl\x01x"), long_name, std::string("")}) {
    const std::string m = write(d, "m.yaml", "items:\n  - autocorr: a.tiff\n  - autocorr: b.tiff\n    name: \"" +
                                                 (bad == "ctl\x01x" ? std::string("ctl\\x01x") : bad) + "\"\n");
    try {
      load_manifest(m);
      ADD_FAILURE() << "accepted the name '" << bad << "'";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("m.yaml:4"), std::string::npos) << what;  // the line of the name
      EXPECT_NE(what.find("name"), std::string::npos) << what;
    }
  }
  // Names made from file names are always safe, and stay distinct.
  for (const std::string& path : std::vector<std::string>{"/x/..", "/x/.hidden.png", "/x/" + std::string(300, 'y') + ".png", "/x/a b\tc.png", "/x/..png"}) {
    const std::string n = item_name_from(path);
    EXPECT_EQ(unsafe_name_reason(n), "") << path << " -> " << n;
  }
  const Manifest m = load_manifest(write(d, "ok.yaml", "items:\n  - autocorr: F.tiff\n    name: F-2\n"
                                                       "  - autocorr: x/F.tiff\n    name: F\n  - autocorr: y/F.tiff\n"));
  EXPECT_EQ(m.items[0].name, "F-2");
  EXPECT_EQ(m.items[1].name, "F");
  EXPECT_EQ(m.items[2].name, "F-3");  // "F-2" is taken by the first
}

namespace {

// A batch of one quick HIO item named NAME, run by the real iic.
int run_one_item_batch(const TempDir& d, const std::string& name, const std::string& out, std::string* log) {
  const std::string a = autocorr_file(d, "latin-F", 16);
  const std::string manifest = write(d, "one.yaml", "set: ['reconstruct.methods=[hio]', hio.iterations=30, hio.starts=1]\n"
                                                    "items:\n  - autocorr: " + a + "\n    name: " + name + "\n");
  return run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet", log);
}

std::set<std::string> names_in(const std::string& dir) {
  std::set<std::string> s;
  for (const auto& e : fs::directory_iterator(dir)) s.insert(e.path().filename().string());
  return s;
}

}  // namespace

TEST(BatchSafety, APlantedLinkOrAForeignFolderIsRefusedAndLeftAlone) {
  TempDir d;
  const std::string out = d / "batch", victim = d / "victim";
  fs::create_directories(out + "/items");
  fs::create_directories(victim);
  iic::test::write_file(victim + "/precious.png", "mine");
  // A link where the item's folder would be.
  fs::create_directory_symlink(victim, out + "/items/F");
  std::string log;
  EXPECT_EQ(run_one_item_batch(d, "F", out, &log), 1) << log;
  EXPECT_NE(log.find("is a link"), std::string::npos) << log;
  EXPECT_EQ(names_in(victim), std::set<std::string>{"precious.png"});
  EXPECT_EQ(iic::test::read_file(victim + "/precious.png"), "mine");
  // A folder someone else made there, holding files with iic's own names.
  fs::remove(out + "/items/F");
  fs::create_directories(out + "/items/F");
  iic::test::write_file(out + "/items/F/recon_hio.tiff", "theirs");
  EXPECT_EQ(run_one_item_batch(d, "F", out, &log), 1) << log;
  EXPECT_NE(log.find("not made by iic batch"), std::string::npos) << log;
  EXPECT_EQ(names_in(out + "/items/F"), std::set<std::string>{"recon_hio.tiff"});
  EXPECT_EQ(iic::test::read_file(out + "/items/F/recon_hio.tiff"), "theirs");
}

TEST(BatchSafety, RedoingAnUnfinishedItemRemovesOnlyWhatIicWrites) {
  TempDir d;
  const std::string out = d / "batch";
  std::string log;
  ASSERT_EQ(run_one_item_batch(d, "F", out, &log), 0) << log;
  const std::string item = out + "/items/F";
  // Make it look unfinished, with a user's file and subfolder beside the outputs.
  fs::remove(item + "/summary.json");
  iic::test::write_file(item + "/.tmp-123-0-recon_hio.tiff", "half");
  iic::test::write_file(item + "/notes.dat", "keep me");
  fs::create_directories(item + "/mine");
  iic::test::write_file(item + "/mine/a.png", "keep me too");
  ASSERT_EQ(run_one_item_batch(d, "F", out, &log), 0) << log;
  EXPECT_TRUE(fs::exists(item + "/summary.json"));
  EXPECT_FALSE(fs::exists(item + "/.tmp-123-0-recon_hio.tiff"));
  EXPECT_EQ(iic::test::read_file(item + "/notes.dat"), "keep me");
  EXPECT_EQ(iic::test::read_file(item + "/mine/a.png"), "keep me too");
}

TEST(BatchSafety, CheckedItemDirRefusesEveryWayOut) {
  TempDir d;
  fs::create_directories(d / "b/items");
  for (const char* bad : {"../x", "..", ".", "a/b", ".x"}) EXPECT_THROW(checked_item_dir(d / "b", bad), FolderRefused) << bad;
  EXPECT_EQ(checked_item_dir(d / "b", "ok"), d / "b/items/ok");
  fs::create_directory_symlink(d.str(), d / "b/items/link");
  EXPECT_THROW(checked_item_dir(d / "b", "link"), FolderRefused);
  EXPECT_TRUE(is_tool_output("recon_dip.tiff") && is_tool_output(".tmp-1-2-summary.json") && is_tool_output("log.txt"));
  EXPECT_FALSE(is_tool_output("notes.dat") || is_tool_output(kItemMark) || is_tool_output("data.npy"));
}

// ---- Claims.

TEST(BatchClaims, OneHolderAtATimeAndAGoneHolderIsTakenOver) {
  TempDir d;
  ItemClaim a, b;
  ASSERT_TRUE(ItemClaim::try_take(d.str(), "F", a).taken);
  const auto second = ItemClaim::try_take(d.str(), "F", b);  // this process is alive: held
  EXPECT_FALSE(second.taken);
  EXPECT_NE(second.held_by.find(":" + std::to_string(getpid()) + " "), std::string::npos) << second.held_by;
  a.release();
  EXPECT_FALSE(fs::exists(d / "claims/F"));
  ASSERT_TRUE(ItemClaim::try_take(d.str(), "F", b).taken);
  b.release();

  // A holder on this host whose process has ended.
  const pid_t child = fork();
  if (child == 0) _exit(0);
  waitpid(child, nullptr, 0);
  ClaimHolder gone = this_process_holder();
  gone.pid = child;
  EXPECT_FALSE(holder_alive_here(gone));
  nlohmann::json j = {{"host", gone.host}, {"boot_id", gone.boot_id}, {"pid", gone.pid}, {"start_ticks", gone.start_ticks},
                      {"started", gone.started}};
  iic::test::write_file(d / "claims/F", j.dump());
  auto t = ItemClaim::try_take(d.str(), "F", a);
  EXPECT_TRUE(t.taken);
  EXPECT_NE(t.took_over.find("no longer runs"), std::string::npos) << t.took_over;
  a.release();

  // Another host: alive while its heartbeat is fresh, taken over when it is stale.
  j["host"] = "node-elsewhere";
  iic::test::write_file(d / "claims/F", j.dump());
  EXPECT_FALSE(ItemClaim::try_take(d.str(), "F", a, 300).taken);
  const auto old = fs::file_time_type::clock::now() - std::chrono::hours(1);
  fs::last_write_time(d / "claims/F", old);
  t = ItemClaim::try_take(d.str(), "F", a, 300);
  EXPECT_TRUE(t.taken);
  EXPECT_NE(t.took_over.find("no heartbeat"), std::string::npos) << t.took_over;
  a.heartbeat();
  EXPECT_GT(fs::last_write_time(d / "claims/F"), old + std::chrono::minutes(59));
}

namespace {

// A stand-in for iic that records each run it is given (one line in
// RUNS), takes a moment, and finishes the item as iic run does.
std::string counting_runner(const TempDir& d, const std::string& runs) {
  const std::string path = d / "fake-iic.sh";
  iic::test::write_file(path, "#!/bin/sh\n# run --quiet --out DIR ...\nout=$4\necho \"$out\" >> " + runs +
                                  "\nsleep 0.2\necho '{}' > \"$out/summary.json\"\n");
  fs::permissions(path, fs::perms::owner_all);
  return path;
}

Manifest items_named(int n) {
  Manifest m;
  for (int k = 0; k < n; ++k) {
    BatchItem it;
    it.kind = "autocorr", it.inputs = {"x.tiff"}, it.name = "item" + std::to_string(k);
    m.items.push_back(it);
  }
  return m;
}

}  // namespace

TEST(BatchClaims, SeveralProcessesOnOneFolderRunEveryItemExactlyOnce) {
  for (const int processes : {2, 3, 5}) {
    TempDir d;
    const std::string runs = d / "runs.txt", out = d / "batch";
    const Manifest m = items_named(8);
    write_batch_plan(out, m);
    BatchOptions opt;
    opt.iic = counting_runner(d, runs);
    opt.quiet = true;
    opt.wait = true, opt.wait_poll_seconds = 0.05;
    std::vector<pid_t> pids;
    for (int p = 0; p < processes; ++p) {
      const pid_t pid = fork();
      if (pid == 0) {
        const BatchSummary s = run_batch(out, m, opt);
        _exit(s.failed == 0 && s.claimed_elsewhere == 0 && s.done + s.skipped_done == 8 ? 0 : 1);
      }
      pids.push_back(pid);
    }
    for (pid_t pid : pids) {
      int st = 0;
      waitpid(pid, &st, 0);
      EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << processes << " processes";
    }
    std::multiset<std::string> ran;
    std::istringstream lines(iic::test::read_file(runs));
    for (std::string l; std::getline(lines, l);) ran.insert(fs::path(l).filename().string());
    EXPECT_EQ(ran.size(), 8u) << processes << " processes: " << iic::test::read_file(runs);
    for (const auto& it : m.items) {
      EXPECT_EQ(ran.count(it.name), 1u) << it.name << " with " << processes << " processes";
      EXPECT_EQ(item_status(out, it), ItemStatus::kDone);
    }
    EXPECT_TRUE(fs::is_empty(out + "/claims")) << "claims left behind";
  }
}

TEST(BatchClaims, TwoRealBatchesAtOnceDoEachItemOnceAndCollectShowsAllDone) {
  TempDir d;
  std::string items;
  for (const char* g : {"latin-F", "cjk-wang", "greek-lambda", "latin-N"}) items += "  - autocorr: " + autocorr_file(d, g, 16) + "\n";
  const std::string manifest =
      write(d, "m.yaml", "set: ['reconstruct.methods=[hio]', hio.iterations=200, hio.starts=2]\nitems:\n" + items);
  const std::string out = d / "batch";
  const std::string cmd = std::string(IIC_BINARY) + " batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet --wait";
  std::vector<FILE*> procs;
  for (int p = 0; p < 3; ++p) procs.push_back(popen((cmd + " 2>&1").c_str(), "r"));
  int done_now = 0;
  for (FILE* f : procs) {
    std::string text;
    char buf[4096];
    while (fgets(buf, sizeof buf, f)) text += buf;
    const int st = pclose(f);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << text;
    const size_t at = text.find(" done now");
    ASSERT_NE(at, std::string::npos) << text;
    done_now += std::stoi(text.substr(text.rfind(' ', at - 1) + 1));
  }
  EXPECT_EQ(done_now, 4);  // between them, each item once
  std::string log;
  ASSERT_EQ(run_iic("batch collect " + out, &log), 0) << log;
  const auto table = read_json(out + "/batch.json");
  EXPECT_EQ(table["done"], 4);
  EXPECT_EQ(table["pending"], 0);
}

// ---- Full disks and shared files.

namespace {

// A real, small file system (tmpfs of `kib` KiB) at DIR, unmounted at scope
// exit; mounted() is false where this process may not mount (not root, or
// in a container without the right): the tests then skip, saying why.
class SmallFileSystem {
 public:
  SmallFileSystem(const std::string& dir, int kib) : dir_(dir) {
    fs::create_directories(dir);
    mounted_ = std::system(("mount -t tmpfs -o size=" + std::to_string(kib) + "k iic-test " + dir + " 2>/dev/null").c_str()) == 0;
  }
  ~SmallFileSystem() {
    if (mounted_) std::system(("umount " + dir_).c_str());
  }
  bool mounted() const { return mounted_; }
  // Fills it to within `leave_kib` KiB of full.
  void fill_leaving(int leave_kib) const {
    std::system(("head -c $(( $(df -k --output=avail " + dir_ + " | tail -1) * 1024 - " + std::to_string(leave_kib) +
                 " * 1024 )) /dev/zero > " + dir_ + "/filler 2>/dev/null").c_str());
  }
  void make_read_only() const { std::system(("mount -o remount,ro " + dir_).c_str()); }

 private:
  std::string dir_;
  bool mounted_ = false;
};

// Every file under `dir` whose name marks a half-written temporary.
std::vector<std::string> temporaries_under(const std::string& dir) {
  std::vector<std::string> t;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp") != std::string::npos) t.push_back(e.path().string());
  return t;
}

}  // namespace

TEST(BatchSafety, AFullDiskFailsTheItemClearlyLeavesNothingHalfWrittenAndTheBatchGoesOn) {
  TempDir d;
  const SmallFileSystem small(d / "small", 256);
  if (!small.mounted()) GTEST_SKIP() << "cannot mount a tmpfs here (needs root): the full-disk test did not run";
  std::string items;
  for (const char* g : {"latin-F", "cjk-wang"}) items += "  - autocorr: " + autocorr_file(d, g, 32) + "\n";
  const std::string manifest =
      write(d, "m.yaml", "set: ['reconstruct.methods=[hio]', hio.iterations=30, hio.starts=1]\nitems:\n" + items);
  const std::string out = d / "small/batch";
  std::string log;
  // The plan is written, then the disk fills: each item's outputs cannot all be written.
  ASSERT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --dry-run", &log), 0) << log;
  fs::create_directories(out);
  small.fill_leaving(24);
  EXPECT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1", &log), 1) << log;
  EXPECT_NE(log.find("latin-F FAILED"), std::string::npos) << log;  // both items tried: the batch went on
  EXPECT_NE(log.find("cjk-wang FAILED"), std::string::npos) << log;
  EXPECT_NE(log.find("2 failed"), std::string::npos) << log;
  EXPECT_EQ(temporaries_under(d / "small"), std::vector<std::string>{});
  EXPECT_TRUE(!fs::exists(out + "/claims") || fs::is_empty(out + "/claims")) << "a claim left behind";
  for (const char* g : {"latin-F", "cjk-wang"}) EXPECT_FALSE(fs::exists(out + "/items/" + g + "/summary.json")) << g;
  // The error names the file it could not write (in the item's log, or on the console when even that failed).
  const std::string item_log = iic::test::read_file(out + "/items/latin-F/log.txt") + log;
  EXPECT_NE(item_log.find(out + "/items/latin-F/"), std::string::npos) << item_log;

  // iic run and iic reconstruct on the full disk: exit 1, the file named, nothing half-written.
  for (const std::string& cmd : std::vector<std::string>{"reconstruct --autocorr " + d / "latin-F.tiff" + " --method hio --iters 30 --out " + d / "small/rec",
                                "run --config " + std::string(IIC_SOURCE_DIR) + "/configs/default.yaml --set 'reconstruct.methods=[hio]' --out " + d / "small/run"}) {
    EXPECT_EQ(run_iic(cmd + " --threads 1", &log), 1) << cmd << "\n" << log;
    EXPECT_NE(log.find("could not write " + d / "small/"), std::string::npos) << cmd << "\n" << log;
    EXPECT_EQ(temporaries_under(d / "small"), std::vector<std::string>{}) << cmd;
  }
  // A read-only folder: a clear error naming the file, nothing written.
  small.make_read_only();
  EXPECT_NE(run_iic("batch --manifest " + manifest + " --out " + d / "small/other --threads 1", &log), 0) << log;
  EXPECT_NE(log.find(d / "small/other"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(d / "small/other"));
}

TEST(BatchSafety, TheFftWisdomWrittenByManyProcessesAtOnceStaysReadable) {
  TempDir d;
  const std::string sim = write(d, "sim.yaml", "simulate: {object: latin-F, size: 16, subimage: 96, tiles: [2, 2], frames: 1, photons: 100, seed: 1}\n");
  std::string log;
  ASSERT_EQ(run_iic("simulate --config " + sim + " --out " + d / "sim", &log), 0) << log;
  const std::string wisdom = d / "fftw-wisdom";
  std::vector<FILE*> procs;
  for (int size : {40, 44, 48, 54, 60, 64}) {  // measured plans, each process adding its own
    const std::string cmd = "env -u IIC_FFTW_PLANNER IIC_FFTW_WISDOM=" + wisdom + " " + IIC_BINARY + " autocorr --frames " +
                            d / "sim/frames.tiff" + " --subimage " + std::to_string(size) + " --out " + d / ("fe" + std::to_string(size)) + " 2>&1";
    procs.push_back(popen(cmd.c_str(), "r"));
  }
  for (FILE* f : procs) {
    std::string text;
    char buf[4096];
    while (fgets(buf, sizeof buf, f)) text += buf;
    EXPECT_EQ(pclose(f), 0) << text;
  }
  ASSERT_TRUE(fs::exists(wisdom));
  EXPECT_EQ(temporaries_under(d.str()), std::vector<std::string>{});
  // Readable by FFTW itself (its parser rejects a torn file), and by iic again.
  const std::string text = iic::test::read_file(wisdom);
  EXPECT_EQ(text.rfind("(fftw-3", 0), 0u) << text.substr(0, 80);
  EXPECT_EQ(fftw_import_wisdom_from_filename(wisdom.c_str()), 1);
  const auto again = iic::test::run_iic_env("IIC_FFTW_PLANNER= IIC_FFTW_WISDOM=" + wisdom,
                                            "autocorr --frames " + d / "sim/frames.tiff" + " --subimage 64 --out " + d / "again");
  EXPECT_EQ(again.code, 0) << again.out;
  EXPECT_EQ(again.out.find("measuring the FFT plan"), std::string::npos) << "the wisdom was not used: " << again.out;
}
