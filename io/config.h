#pragma once
// YAML scene and run files, read with yaml-cpp and mapped onto typed option
// structs by the libraries that own them. Every error names the file, the
// line, the key and what was expected; unknown keys are errors that suggest
// the closest valid key.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace iic {

class ConfigSection;

class Config {
 public:
  // Throws InputError for a missing file or a YAML syntax error (with line).
  static Config load(const std::string& path);
  static Config from_string(const std::string& yaml, const std::string& name = "<string>");
  // A mapping of sections built in code (the Python module's keyword dicts).
  static Config from_node(YAML::Node root, const std::string& name);
  Config();

  // "a.b.c=VALUE": VALUE is parsed as YAML ("[-0.78,0,0.86]", "1e-3", "ssim").
  // A list element is addressed by index or by x/y/z ("scene.t.x=-0.5").
  void set(const std::string& assignment);

  ConfigSection section(const std::string& key) const;  // empty section if absent
  ConfigSection root() const;
  const std::string& name() const { return name_; }
  std::string dump() const;  // the resolved config as YAML
  // A message "SECTION.KEY: what" (an options struct's validate()) with
  // where that key's value was given in front: "file:line: key 'SECTION.KEY':
  // what", "file (from --set 'K=V'): ..."; unchanged if the key was not given.
  std::string locate(const std::string& message) const;
  YAML::Node node() const { return root_; }

 private:
  YAML::Node root_;
  std::string name_;
  // The --set assignments in order, for messages that name the one a
  // value came from.
  std::shared_ptr<std::vector<std::string>> sets_ = std::make_shared<std::vector<std::string>>();
};

// A view of one mapping inside a Config. `path` is the dotted key prefix used
// in messages.
class ConfigSection {
 public:
  ConfigSection(YAML::Node node, std::string path, std::string file,
                std::shared_ptr<const std::vector<std::string>> sets = nullptr);

  bool has(const std::string& key) const;
  ConfigSection child(const std::string& key) const;

  double get_double(const std::string& key, double fallback) const;
  double require_double(const std::string& key) const;
  long get_int(const std::string& key, long fallback) const;
  // The same for an int field: a value outside int's range is an error (a
  // narrowing cast would silently change it: 99999999999 -> 1215752191).
  int get_int32(const std::string& key, int fallback) const;
  bool get_bool(const std::string& key, bool fallback) const;
  std::string get_string(const std::string& key, const std::string& fallback) const;
  std::string require_string(const std::string& key) const;
  // A list of numbers; `count` > 0 requires exactly that many.
  std::vector<double> get_doubles(const std::string& key, size_t count, std::vector<double> fallback) const;
  std::vector<double> require_doubles(const std::string& key, size_t count) const;
  std::vector<std::string> get_strings(const std::string& key, std::vector<std::string> fallback) const;

  // Throws InputError for any key not in `allowed`, suggesting the closest.
  void check_keys(const std::vector<std::string>& allowed) const;
  // "file:line: key 'path.key'" for messages.
  std::string where(const std::string& key) const;
  [[noreturn]] void fail(const std::string& key, const std::string& expected) const;

  const std::string& path() const { return path_; }
  const std::string& file() const { return file_; }
  const YAML::Node& node() const { return node_; }

 private:
  YAML::Node value(const std::string& key) const;
  // "file:line", or for a value given by --set "file (from --set 'KEY=VALUE')"
  // ("--set 'KEY=VALUE'" over the defaults); `full_key` finds the assignment.
  std::string origin(const YAML::Node& n, const std::string& full_key) const;
  YAML::Node node_;
  std::string path_;
  std::string file_;
  std::shared_ptr<const std::vector<std::string>> sets_;
};

// Edit distance, for "did you mean" suggestions.
size_t edit_distance(const std::string& a, const std::string& b);

}  // namespace iic
