#include "batch/claim.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/error.h"

namespace fs = std::filesystem;

namespace iic {

namespace {

std::string first_line_of(const std::string& path) {
  std::ifstream f(path);
  std::string s;
  std::getline(f, s);
  return s;
}

// Field 22 of /proc/PID/stat (after the command name, which may hold spaces).
unsigned long long start_ticks_of(long pid) {
  const std::string s = first_line_of("/proc/" + std::to_string(pid) + "/stat");
  const size_t close = s.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream in(s.substr(close + 2));
  std::string field;
  for (int k = 3; k <= 22 && in >> field; ++k)
    if (k == 22) return std::stoull(field);
  return 0;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string holder_json(const ClaimHolder& h) {
  return nlohmann::json{{"host", h.host}, {"boot_id", h.boot_id}, {"pid", h.pid}, {"start_ticks", h.start_ticks},
                        {"started", h.started}}
             .dump() +
         "\n";
}

bool read_holder(const std::string& path, ClaimHolder& h, std::string& content) {
  std::ifstream f(path);
  if (!f) return false;
  std::stringstream s;
  s << f.rdbuf();
  content = s.str();
  try {
    const auto j = nlohmann::json::parse(content);
    h.host = j.at("host"), h.boot_id = j.at("boot_id"), h.pid = j.at("pid");
    h.start_ticks = j.at("start_ticks"), h.started = j.at("started");
    return true;
  } catch (const std::exception&) {
    h = ClaimHolder{};  // unreadable: judged by its age alone
    return true;
  }
}

double age_seconds(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return 0;
  return std::difftime(std::time(nullptr), st.st_mtime);
}

// Why the holder's claim no longer holds, or "" while it does.
std::string stale_reason(const ClaimHolder& h, double age, double stale_after_s) {
  const ClaimHolder me = this_process_holder();
  if (!h.host.empty() && h.host == me.host && h.boot_id == me.boot_id)
    return holder_alive_here(h) ? "" : "its process no longer runs";
  if (!h.host.empty() && h.host == me.host) return "the host has restarted since";
  if (age > stale_after_s) return "no heartbeat for " + std::to_string(long(age)) + " s";
  return "";
}

std::string errno_text(int e) { return std::strerror(e); }

// Makes `path` hold `content` if it does not exist yet: the content goes to
// a temporary first, then link(2) gives it the name atomically. False if the
// name exists; RunError if the file cannot be written.
bool link_new(const std::string& path, const std::string& content) {
  static std::atomic<int> counter{0};
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) throw RunError("cannot write the claim " + tmp + ": " + errno_text(errno));
  const ssize_t n = ::write(fd, content.data(), content.size());
  const int write_errno = errno;
  const bool ok = n == ssize_t(content.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) {
    ::unlink(tmp.c_str());
    throw RunError("cannot write the claim " + tmp + ": " + errno_text(n < 0 ? write_errno : ENOSPC));
  }
  const int rc = ::link(tmp.c_str(), path.c_str());
  const int link_errno = errno;
  struct stat st {};
  // Over NFS a link can succeed while its reply is lost: the count of names tells.
  const bool linked = rc == 0 || (::stat(tmp.c_str(), &st) == 0 && st.st_nlink == 2);
  ::unlink(tmp.c_str());
  if (linked) return true;
  if (link_errno == EEXIST) return false;
  throw RunError("cannot make the claim " + path + ": " + errno_text(link_errno));
}

}  // namespace

std::string ClaimHolder::text() const {
  if (host.empty()) return "an unreadable claim";
  return host + ":" + std::to_string(pid) + " since " + started;
}

ClaimHolder this_process_holder() {
  // Computed once per process (a forked child is a process of its own).
  static thread_local ClaimHolder me;
  if (me.pid != ::getpid()) {
    char name[256] = {};
    ::gethostname(name, sizeof name - 1);
    me.host = name;
    me.boot_id = first_line_of("/proc/sys/kernel/random/boot_id");
    me.pid = ::getpid();
    me.start_ticks = start_ticks_of(me.pid);
  }
  ClaimHolder h = me;
  h.started = utc_now();
  return h;
}

bool holder_alive_here(const ClaimHolder& h) {
  return h.pid > 0 && start_ticks_of(h.pid) == h.start_ticks && h.start_ticks != 0;
}

ItemClaim::ItemClaim(ItemClaim&& o) noexcept : path_(std::move(o.path_)), content_(std::move(o.content_)) {
  o.path_.clear();
}

ItemClaim& ItemClaim::operator=(ItemClaim&& o) noexcept {
  if (this != &o) {
    release();
    path_ = std::move(o.path_), content_ = std::move(o.content_);
    o.path_.clear();
  }
  return *this;
}

ItemClaim::~ItemClaim() { release(); }

ItemClaim::Attempt ItemClaim::try_take(const std::string& batch_dir, const std::string& name, ItemClaim& claim,
                                       double stale_after_s) {
  const fs::path dir = fs::path(batch_dir) / "claims";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw RunError("cannot make the claims folder " + dir.string() + ": " + ec.message());
  const std::string path = (dir / name).string();
  const std::string mine = holder_json(this_process_holder());
  Attempt a;
  for (int round = 0; round < 3; ++round) {
    if (link_new(path, mine)) {
      claim.adopt(path, mine);
      a.taken = true;
      return a;
    }
    ClaimHolder h;
    std::string judged;
    if (!read_holder(path, h, judged)) continue;  // released meanwhile: try again
    const std::string why = stale_reason(h, age_seconds(path), stale_after_s);
    if (why.empty()) {
      a.held_by = h.text();
      return a;
    }
    // Stale: one process at a time may remove it, and only the claim it judged.
    const std::string lock = path + ".takeover";
    if (!link_new(lock, mine)) {
      if (age_seconds(lock) > 60) ::unlink(lock.c_str());  // a taker that died within its takeover
      a.held_by = h.text() + " (being taken over)";
      return a;
    }
    ClaimHolder now;
    std::string content;
    if (read_holder(path, now, content) && content == judged) ::unlink(path.c_str());
    const bool taken = link_new(path, mine);
    ::unlink(lock.c_str());
    if (taken) {
      claim.adopt(path, mine);
      a.taken = true;
      a.took_over = h.text() + ": " + why;
      return a;
    }
  }
  ClaimHolder h;
  std::string content;
  a.held_by = read_holder(path, h, content) ? h.text() : "another process";
  return a;
}

void ItemClaim::adopt(const std::string& path, const std::string& content) {
  release();
  path_ = path, content_ = content;
}

void ItemClaim::heartbeat() const {
  if (held()) ::utimensat(AT_FDCWD, path_.c_str(), nullptr, 0);
}

void ItemClaim::release() {
  if (!held()) return;
  ClaimHolder h;
  std::string content;
  if (read_holder(path_, h, content) && content == content_) ::unlink(path_.c_str());
  path_.clear();
}

}  // namespace iic
