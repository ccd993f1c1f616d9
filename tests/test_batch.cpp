// iic batch: manifests and globs, shards that partition the items, failures
// recorded among good items, resume after SIGKILL, collect on partial and
// complete sets.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "batch/manifest.h"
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
  // A rerun leaves the done items alone and tries the failed one again.
  const auto before = fs::last_write_time(out + "/items/latin-F/summary.json");
  EXPECT_EQ(run_iic("batch --manifest " + manifest + " --out " + out + " --threads 1 --quiet", &log), 1) << log;
  EXPECT_EQ(fs::last_write_time(out + "/items/latin-F/summary.json"), before);
  EXPECT_NE(log.find("2 already done"), std::string::npos) << log;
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
