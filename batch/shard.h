#pragma once
// Which items of a batch this process runs: shard I of N takes the items
// whose index k (in the manifest's expanded order) has k mod N = I, so every
// item belongs to exactly one shard however the shards are scheduled.
#include <cstddef>
#include <map>
#include <optional>
#include <string>

namespace iic {

struct Shard {
  int index = 0;  // I, in [0, count)
  int count = 1;  // N
  bool contains(size_t item) const { return int(item % size_t(count)) == index; }
};

// "I/N" (0 <= I < N); throws InputError otherwise.
Shard parse_shard(const std::string& text);

// Under a Slurm job array: SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN (0 if
// unset) of SLURM_ARRAY_TASK_COUNT; nullopt outside one. `env` maps names to
// values (the process environment in the CLI).
std::optional<Shard> shard_from_slurm(const std::map<std::string, std::string>& env);

// SLURM_CPUS_PER_TASK, if set and positive.
std::optional<int> slurm_cpus_per_task(const std::map<std::string, std::string>& env);

// The Slurm variables above from the process environment.
std::map<std::string, std::string> slurm_environment();

}  // namespace iic
