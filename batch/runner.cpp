#include "batch/runner.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "batch/claim.h"
#include "batch/item_folder.h"
#include "io/atomic_file.h"
#include "io/error.h"
#include "io/interrupt.h"

namespace fs = std::filesystem;

namespace iic {

const char* status_name(ItemStatus s) {
  switch (s) {
    case ItemStatus::kDone: return "done";
    case ItemStatus::kFailed: return "failed";
    default: return "pending";
  }
}

std::string item_dir(const std::string& batch_dir, const BatchItem& item) {
  return (fs::path(batch_dir) / "items" / item.name).string();
}

ItemStatus item_status(const std::string& batch_dir, const BatchItem& item) {
  const fs::path d = item_dir(batch_dir, item);
  if (fs::exists(d / "summary.json")) {
    try {
      std::ifstream f(d / "summary.json");
      const auto j = nlohmann::json::parse(f);
      if (!j.value("interrupted", false)) return ItemStatus::kDone;
    } catch (const std::exception&) {
    }
  }
  if (fs::exists(d / "failed.json")) return ItemStatus::kFailed;
  return ItemStatus::kPending;
}

namespace {

nlohmann::json item_json(const BatchItem& it) {
  return {{"name", it.name}, {"kind", it.kind}, {"inputs", it.inputs}, {"roi", it.roi}, {"truth", it.truth}, {"set", it.sets}};
}

BatchItem item_from_json(const nlohmann::json& j) {
  BatchItem it;
  it.name = j.at("name"), it.kind = j.at("kind"), it.inputs = j.at("inputs").get<std::vector<std::string>>();
  it.roi = j.value("roi", ""), it.truth = j.value("truth", "");
  it.sets = j.at("set").get<std::vector<std::string>>();
  return it;
}

std::string yaml_list(const std::vector<std::string>& v) {
  YAML::Emitter e;
  e << YAML::Flow << v;
  return e.c_str();
}

// A YAML scalar that reads back as exactly `v` (a path may hold ": " or "#").
std::string yaml_scalar(const std::string& v) {
  YAML::Emitter e;
  e << YAML::DoubleQuoted << v;
  return e.c_str();
}

struct ChildResult {
  int status = -1;    // the exit status (128 + signal when killed), -1 if it could not start
  std::string tail;   // the end of its output, kept here too: a full disk may have lost the log
};

// Moves what the child wrote to the log file and the tail; false at its end.
bool drain(int from, int log_fd, std::string& tail, size_t max_tail) {
  char buf[4096];
  const ssize_t n = ::read(from, buf, sizeof buf);
  if (n <= 0) return n < 0 && errno == EINTR;
  if (log_fd >= 0 && ::write(log_fd, buf, size_t(n)) < 0) {}  // a full disk: the tail still has it
  tail.append(buf, size_t(n));
  if (tail.size() > 2 * max_tail) tail.erase(0, tail.size() - max_tail);
  return true;
}

// fork + exec: the child's output goes through a pipe to `log` and to the
// result's tail, and it is killed when the batch dies (PR_SET_PDEATHSIG), so
// no orphan finishes an item later. While it runs, `alive` is called every
// ItemClaim::kHeartbeatSeconds; a SIGTERM sent to the batch alone (Slurm's
// requeue or scancel) is passed on as Ctrl-C, so the child keeps its best.
ChildResult run_child(const std::string& exe, const std::vector<std::string>& args, const std::string& log,
                      const std::function<void()>& alive) {
  constexpr size_t kTail = 2000;
  std::vector<std::string> argv_s{exe};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;  // made before fork: the child only calls exec
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  ChildResult res;
  int out[2];
  if (::pipe2(out, O_CLOEXEC) != 0) return res;
  const int log_fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);  // the batch died before prctl
    dup2(out[1], 1), dup2(out[1], 2);
    execv(exe.c_str(), argv.data());
    const std::string why = "iic batch: cannot run " + exe + ": " + std::strerror(errno) + "\n";
    if (::write(2, why.data(), why.size()) < 0) {}
    _exit(127);
  }
  ::close(out[1]);
  if (pid < 0) {
    ::close(out[0]);
    if (log_fd >= 0) ::close(log_fd);
    return res;
  }
  bool passed_on = false;
  auto last_beat = std::chrono::steady_clock::now();
  for (bool open = true; open;) {
    pollfd p{out[0], POLLIN, 0};
    if (::poll(&p, 1, 200) > 0) open = drain(out[0], log_fd, res.tail, kTail);
    if (terminated() && !passed_on) kill(pid, SIGINT), passed_on = true;
    if (std::chrono::steady_clock::now() - last_beat > std::chrono::duration<double>(ItemClaim::kHeartbeatSeconds)) {
      alive();
      last_beat = std::chrono::steady_clock::now();
    }
  }
  ::close(out[0]);
  if (log_fd >= 0) ::close(log_fd);
  int st = 0;
  while (waitpid(pid, &st, 0) < 0)
    if (errno != EINTR) return res;
  if (res.tail.size() > kTail) res.tail.erase(0, res.tail.size() - kTail);
  res.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return res;
}

std::string duration_text(double s) {
  std::ostringstream o;
  if (s >= 3600) o << int(s / 3600) << " h " << int(s / 60) % 60 << " min";
  else if (s >= 60) o << int(s / 60) << " min " << int(s) % 60 << " s";
  else o << int(s + 0.5) << " s";
  return o.str();
}

}  // namespace

void write_batch_plan(const std::string& batch_dir, const Manifest& m) {
  fs::create_directories(fs::path(batch_dir) / "items");
  nlohmann::json j = nlohmann::json::array();
  for (const auto& it : m.items) j.push_back(item_json(it));
  write_text_atomically((fs::path(batch_dir) / "items.json").string(), j.dump(2) + "\n");
  YAML::Emitter e;
  e << (m.base && m.base.IsMap() ? m.base : YAML::Node(YAML::NodeType::Map));
  write_text_atomically((fs::path(batch_dir) / "base.yaml").string(), std::string(e.c_str()) + "\n");
}

Manifest read_batch_plan(const std::string& batch_dir) {
  const fs::path p = fs::path(batch_dir) / "items.json";
  std::ifstream f(p);
  if (!f) throw InputError(batch_dir + ": not a batch folder (no items.json; run iic batch --out " + batch_dir + " first)");
  Manifest m;
  try {
    for (const auto& j : nlohmann::json::parse(f)) m.items.push_back(item_from_json(j));
  } catch (const std::exception& e) {
    throw InputError(p.string() + ": unreadable (" + e.what() + ")");
  }
  return m;
}

ItemSettings item_settings(const std::string& batch_dir, const BatchItem& item) {
  ItemSettings s;
  if (item.kind == "config") {
    s.config = item.inputs.front();
  } else {
    s.config = (fs::path(batch_dir) / "base.yaml").string();
    if (item.kind == "autocorr") s.sets.push_back("input.autocorr=" + yaml_scalar(item.inputs.front()));
    else s.sets.push_back("input.frames=" + yaml_list(item.inputs));
  }
  if (!item.roi.empty()) s.sets.push_back("input.roi=" + yaml_scalar(item.roi));
  if (!item.truth.empty()) s.sets.push_back("input.truth=" + yaml_scalar(item.truth));
  s.sets.insert(s.sets.end(), item.sets.begin(), item.sets.end());
  return s;
}

std::vector<std::string> item_arguments(const std::string& batch_dir, const BatchItem& item, const std::string& out,
                                        int threads) {
  const ItemSettings s = item_settings(batch_dir, item);
  std::vector<std::string> a{"run", "--quiet", "--out", out, "--config", s.config};
  for (const auto& set : s.sets) a.insert(a.end(), {"--set", set});
  if (threads > 0) a.insert(a.end(), {"--threads", std::to_string(threads)});
  return a;
}

namespace {

struct ItemOutcome {
  enum Kind { kDone, kFailed, kRefused, kClaimed, kAlreadyDone, kInterrupted };
  ItemOutcome(Kind k, int s = 0, std::string n = "") : kind(k), status(s), note(std::move(n)) {}
  Kind kind;
  int status;
  std::string note;    // the holder of a claim, a refusal's reason, a takeover
  std::string reason;  // a failed run's last line (its error)
};

std::string last_line_of(const std::string& text) {
  const size_t end = text.find_last_not_of("\n ");
  if (end == std::string::npos) return "";
  const size_t start = text.find_last_of('\n', end) + 1;  // npos + 1 = 0: the first line
  return text.substr(start, end + 1 - start);
}

void record_failure(const fs::path& dir, int status, const std::string& error) {
  const nlohmann::json f = {{"exit_status", status}, {"error", error}};
  write_text_atomically((dir / "failed.json").string(), f.dump(2) + "\n");
}

// One item under its claim: skipped if another process holds it or it was
// finished meanwhile; else its folder is made (or cleaned of an earlier
// attempt) and `iic run` runs into it.
ItemOutcome run_item(const std::string& batch_dir, const BatchItem& it, const BatchOptions& opt) {
  ItemOutcome out{ItemOutcome::kFailed};
  fs::path dir;
  try {
    dir = checked_item_dir(batch_dir, it.name);
  } catch (const FolderRefused& e) {
    return {ItemOutcome::kRefused, 0, e.what()};
  }
  ItemClaim claim;
  ItemClaim::Attempt a;
  try {
    a = ItemClaim::try_take(batch_dir, it.name, claim, opt.stale_claim_seconds);
  } catch (const RunError& e) {  // the claims folder cannot be written (full disk, read-only)
    return {ItemOutcome::kFailed, -1, e.what()};
  }
  if (!a.taken) return {ItemOutcome::kClaimed, 0, a.held_by};
  if (!a.took_over.empty()) out.note = "took over the claim of " + a.took_over;
  if (item_status(batch_dir, it) == ItemStatus::kDone) return {ItemOutcome::kAlreadyDone, 0, out.note};
  try {
    prepare_item_folder(dir.string());
  } catch (const FolderRefused& e) {
    return {ItemOutcome::kRefused, 0, e.what()};
  } catch (const RunError& e) {
    return {ItemOutcome::kFailed, -1, e.what()};
  }
  const std::string log = (dir / "log.txt").string();
  const ChildResult child = run_child(opt.iic, item_arguments(batch_dir, it, dir.string(), opt.threads), log,
                                     [&] { claim.heartbeat(); });
  out.status = child.status;
  if (out.status == 130 || interrupted()) return {ItemOutcome::kInterrupted, out.status, out.note};
  if (out.status == 0 && item_status(batch_dir, it) == ItemStatus::kDone) return {ItemOutcome::kDone, 0, out.note};
  const std::string error = out.status < 0 ? "could not start " + opt.iic : child.tail;
  out.reason = last_line_of(error);
  try {
    record_failure(dir, out.status, error);
  } catch (const std::exception& e) {  // a full disk: said on the console, the claim still released
    out.note += (out.note.empty() ? "" : "; ") + std::string("failed.json not written: ") + e.what();
  }
  return out;
}

void report_progress(const BatchSummary& sum, const BatchItem& it, const ItemOutcome& o, double elapsed, size_t k,
                     size_t todo) {
  std::string what;
  switch (o.kind) {
    case ItemOutcome::kDone: what = " done"; break;
    case ItemOutcome::kAlreadyDone: what = " done by another process"; break;
    case ItemOutcome::kClaimed: what = " skipped: claimed by " + o.note; break;
    case ItemOutcome::kRefused: what = " REFUSED: " + o.note; break;
    case ItemOutcome::kInterrupted: what = " interrupted"; break;
    default:
      what = " FAILED (exit " + std::to_string(o.status) + ")" + (o.reason.empty() ? "" : ": " + o.reason);
  }
  if (!o.note.empty() && o.kind != ItemOutcome::kClaimed && o.kind != ItemOutcome::kRefused) what += ": " + o.note;
  const double left = elapsed / double(k + 1) * double(todo - k - 1);
  std::cerr << "batch: " << (sum.skipped_done + sum.done) << "/" << sum.in_shard << " done, " << sum.failed
            << " failed; " << it.name << what << "; " << duration_text(left) << " left\n";
}

void count(BatchSummary& sum, const ItemOutcome& o) {
  switch (o.kind) {
    case ItemOutcome::kDone: ++sum.done; break;
    case ItemOutcome::kAlreadyDone: ++sum.skipped_done; break;
    case ItemOutcome::kClaimed: ++sum.claimed_elsewhere; break;
    case ItemOutcome::kRefused: ++sum.refused, ++sum.failed; break;
    case ItemOutcome::kInterrupted: sum.interrupted = true; break;
    default: ++sum.failed;
  }
}

}  // namespace

BatchSummary run_batch(const std::string& batch_dir, const Manifest& m, const BatchOptions& opt) {
  BatchSummary sum;
  std::vector<const BatchItem*> todo;
  for (size_t k = 0; k < m.items.size(); ++k) {
    if (!opt.shard.contains(k)) continue;
    ++sum.in_shard;
    if (item_status(batch_dir, m.items[k]) == ItemStatus::kDone) ++sum.skipped_done;
    else todo.push_back(&m.items[k]);
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<const BatchItem*> claimed;
  for (size_t k = 0; k < todo.size() && !sum.interrupted; ++k) {
    if (interrupted()) {
      sum.interrupted = true;
      break;
    }
    const ItemOutcome o = run_item(batch_dir, *todo[k], opt);
    count(sum, o);
    if (o.kind == ItemOutcome::kClaimed) claimed.push_back(todo[k]);
    // --quiet drops the progress, never a failure's reason.
    if (!opt.quiet || o.kind == ItemOutcome::kRefused || o.kind == ItemOutcome::kFailed)
      report_progress(sum, *todo[k], o, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                      k, todo.size());
  }
  // --wait: the items another process held are waited for, and run here if it let them go unfinished.
  while (opt.wait && !claimed.empty() && !sum.interrupted && !interrupted()) {
    std::this_thread::sleep_for(std::chrono::duration<double>(opt.wait_poll_seconds));
    std::vector<const BatchItem*> still;
    for (const BatchItem* it : claimed) {
      --sum.claimed_elsewhere;
      const ItemOutcome o = run_item(batch_dir, *it, opt);
      count(sum, o);
      if (o.kind == ItemOutcome::kClaimed) still.push_back(it);
      else if (!opt.quiet) report_progress(sum, *it, o, 0, 0, 1);
    }
    claimed.swap(still);
  }
  if (interrupted()) sum.interrupted = true;
  return sum;
}

}  // namespace iic
