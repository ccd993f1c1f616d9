#include "batch/shard.h"

#include <cstdlib>

#include "io/error.h"

namespace iic {

namespace {

std::optional<long> integer(const std::string& s) {
  if (s.empty()) return std::nullopt;
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (*end != '\0') return std::nullopt;
  return v;
}

std::optional<long> env_integer(const std::map<std::string, std::string>& env, const std::string& key) {
  const auto it = env.find(key);
  return it == env.end() ? std::nullopt : integer(it->second);
}

}  // namespace

Shard parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  const auto i = slash == std::string::npos ? std::nullopt : integer(text.substr(0, slash));
  const auto n = slash == std::string::npos ? std::nullopt : integer(text.substr(slash + 1));
  if (!i || !n || *n < 1 || *i < 0 || *i >= *n)
    throw InputError("--shard '" + text + "': expected I/N with 0 <= I < N (e.g. 0/4)");
  return Shard{int(*i), int(*n)};
}

std::optional<Shard> shard_from_slurm(const std::map<std::string, std::string>& env) {
  const auto id = env_integer(env, "SLURM_ARRAY_TASK_ID");
  const auto count = env_integer(env, "SLURM_ARRAY_TASK_COUNT");
  if (!id || !count) return std::nullopt;
  const long min = env_integer(env, "SLURM_ARRAY_TASK_MIN").value_or(0);
  const long index = *id - min;
  if (*count < 1 || index < 0 || index >= *count)
    throw InputError("Slurm array task " + std::to_string(*id) + " (min " + std::to_string(min) + ", count " +
                     std::to_string(*count) + ") is not one of the array's tasks: give --shard I/N");
  return Shard{int(index), int(*count)};
}

std::optional<int> slurm_cpus_per_task(const std::map<std::string, std::string>& env) {
  const auto v = env_integer(env, "SLURM_CPUS_PER_TASK");
  if (!v || *v < 1) return std::nullopt;
  return int(*v);
}

std::map<std::string, std::string> slurm_environment() {
  std::map<std::string, std::string> env;
  for (const char* k : {"SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN", "SLURM_CPUS_PER_TASK"})
    if (const char* v = std::getenv(k)) env[k] = v;
  return env;
}

}  // namespace iic
