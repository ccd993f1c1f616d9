#pragma once
// A claim on one batch item, so that two processes on one batch folder (a
// requeued Slurm task, an array submitted twice, two people) never run the
// same item at once.
//
// The claim is the file DIR/claims/NAME, made by link(2) of a finished
// temporary onto that name: link is atomic and fails if the name exists, on
// local file systems and on NFS alike (the classic NFS lock; O_EXCL is only
// safe on NFSv3 and later, and fcntl locks need a lock daemon that clusters
// do not always run). Its content names the holder: host, boot id, pid and
// the pid's start time. While the item runs, the holder touches the file
// (its heartbeat). A claim is stale when its holder is gone: on the same
// host (same boot), its pid no longer runs the process that took it; on
// another host, its heartbeat is older than `stale_after_s`. A stale claim
// is taken over under a second link-made lock (DIR/claims/NAME.takeover),
// so two processes never both take it.
#include <string>

namespace iic {

struct ClaimHolder {
  std::string host, boot_id;
  long pid = 0;
  unsigned long long start_ticks = 0;  // the pid's start time (/proc/PID/stat), against pid reuse
  std::string started;                 // when the claim was taken (UTC, for people)
  std::string text() const;            // "host:pid since TIME"
};

class ItemClaim {
 public:
  // What became of an attempt.
  struct Attempt {
    bool taken = false;
    std::string held_by;   // when not taken: the holder, for the report
    std::string took_over; // when taken from a stale holder: whose, and why
  };

  ItemClaim() = default;
  ItemClaim(const ItemClaim&) = delete;
  ItemClaim& operator=(const ItemClaim&) = delete;
  ItemClaim(ItemClaim&& o) noexcept;
  ItemClaim& operator=(ItemClaim&& o) noexcept;
  ~ItemClaim();  // releases

  // Tries to claim `name` in DIR/claims (made if absent). Throws RunError
  // when the claim file cannot be written (full disk, read-only folder).
  static Attempt try_take(const std::string& batch_dir, const std::string& name, ItemClaim& claim,
                          double stale_after_s = 300);

  bool held() const { return !path_.empty(); }
  void heartbeat() const;  // touches the file: the holder is alive
  void release();          // removes the file if it is still this process's

  static constexpr double kHeartbeatSeconds = 30;

 private:
  void adopt(const std::string& path, const std::string& content);  // the claim just made is this one's
  std::string path_, content_;
};

// This process as a holder (for tests: another pid on this host).
ClaimHolder this_process_holder();
// Whether a holder's process still runs (same host and boot only).
bool holder_alive_here(const ClaimHolder& h);

}  // namespace iic
