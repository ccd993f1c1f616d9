#pragma once
// Running a batch: each item is `iic run` in its own folder DIR/items/NAME,
// in a child process (a crash or a bad file stops that item only).
//
// An item is done when its summary.json exists (iic writes it last and
// atomically) and does not say it was interrupted; a failed item's folder
// holds failed.json (exit status, the end of its log); any other folder is
// partial and is redone: the files of the earlier attempt are removed
// (only those iic writes, batch/item_folder.h) and the item runs again. An
// item runs only under its claim (batch/claim.h), so two processes on one
// folder never run it twice at once. The child dies with the batch (a
// killed batch leaves no item running), so a rerun finds every finished
// item done and redoes the rest.
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "batch/manifest.h"
#include "batch/shard.h"

namespace iic {

enum class ItemStatus { kPending, kDone, kFailed };
const char* status_name(ItemStatus s);

std::string item_dir(const std::string& batch_dir, const BatchItem& item);
ItemStatus item_status(const std::string& batch_dir, const BatchItem& item);

// The list every shard writes (the same content), which `collect` reads:
// DIR/items.json (the items in order) and DIR/base.yaml.
void write_batch_plan(const std::string& batch_dir, const Manifest& m);
Manifest read_batch_plan(const std::string& batch_dir);  // throws InputError if DIR has none

// What one item's `iic run` reads: its run file and the KEY=VALUE
// assignments over it, in order (its input, roi, truth, then its sets).
struct ItemSettings {
  std::string config;
  std::vector<std::string> sets;
};
ItemSettings item_settings(const std::string& batch_dir, const BatchItem& item);

// The iic arguments (after the program) that run one item into `out`.
std::vector<std::string> item_arguments(const std::string& batch_dir, const BatchItem& item, const std::string& out,
                                        int threads);

struct BatchOptions {
  std::string iic;     // the iic executable to run items with
  Shard shard;
  int threads = 0;     // per item (0: iic's default, all cores)
  bool quiet = false;  // no progress lines
  bool wait = false;   // wait for items another process holds (and run them if it lets them go unfinished)
  double stale_claim_seconds = 300;  // another host's claim without a heartbeat this long is taken over
  double wait_poll_seconds = 2;
};

struct BatchSummary {
  int in_shard = 0, skipped_done = 0, done = 0, failed = 0;
  int claimed_elsewhere = 0;  // held by another process (skipped, or still held when --wait was stopped)
  int refused = 0;            // among `failed`: a folder that is a link, lies outside, or was not made by iic
  bool interrupted = false;
};

// Runs the shard's items that are not done, one at a time, each under its
// claim (batch/claim.h) in its own folder (batch/item_folder.h).
BatchSummary run_batch(const std::string& batch_dir, const Manifest& m, const BatchOptions& opt);

}  // namespace iic
