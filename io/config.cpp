#include "io/config.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "io/error.h"

namespace iic {

namespace {

std::vector<std::string> split_dots(const std::string& key) {
  std::vector<std::string> parts;
  std::stringstream ss(key);
  std::string p;
  while (std::getline(ss, p, '.')) parts.push_back(p);
  return parts;
}

std::string describe(const YAML::Node& n) {
  if (!n.IsDefined() || n.IsNull()) return "nothing";
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a list of " + std::to_string(n.size());
  return "a mapping";
}

int list_index(const std::string& part) {
  if (part == "x") return 0;
  if (part == "y") return 1;
  if (part == "z") return 2;
  if (!part.empty() && std::all_of(part.begin(), part.end(), ::isdigit)) return std::stoi(part);
  return -1;
}

// yaml-cpp keeps both entries of a key given twice and answers with the
// first, so a file's later value would be ignored without a word.
void reject_duplicate_keys(const YAML::Node& n, const std::string& path, const std::string& file) {
  if (n.IsSequence())
    for (const auto& item : n) reject_duplicate_keys(item, path, file);
  if (!n.IsMap()) return;
  std::map<std::string, int> line_of;
  for (const auto& kv : n) {
    if (!kv.first.IsScalar()) continue;
    const std::string key = kv.first.Scalar(), full = path.empty() ? key : path + "." + key;
    const int line = kv.first.Mark().line + 1;
    const auto [it, fresh] = line_of.emplace(key, line);
    if (!fresh)
      throw InputError(file + ":" + std::to_string(line) + ": key '" + full + "' is given twice (first on line " +
                       std::to_string(it->second) + ")");
    reject_duplicate_keys(kv.second, full, file);
  }
}

}  // namespace

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

Config::Config() : root_(YAML::NodeType::Map), name_("<defaults>") {}

Config Config::load(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(path + ": cannot open config file");
  std::stringstream ss;
  ss << f.rdbuf();
  return from_string(ss.str(), path);
}

Config Config::from_node(YAML::Node root, const std::string& name) {
  if (!root.IsMap()) throw InputError(name + ": expected a mapping of sections at the top level");
  Config c;
  c.name_ = name;
  c.root_ = root;
  return c;
}

Config Config::from_string(const std::string& yaml, const std::string& name) {
  Config c;
  c.name_ = name;
  try {
    c.root_ = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    throw InputError(name + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  if (c.root_.IsNull()) c.root_ = YAML::Node(YAML::NodeType::Map);
  if (!c.root_.IsMap()) throw InputError(name + ": expected a mapping of sections at the top level");
  reject_duplicate_keys(c.root_, "", name);
  return c;
}

namespace {

// A copy of a parsed --set value built in code: the parse gave its nodes
// line marks of their own (line 1 of the value), which messages would
// report as a line of the config file.
YAML::Node without_marks(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Scalar: return YAML::Node(n.Scalar());
    case YAML::NodeType::Sequence: {
      YAML::Node out(YAML::NodeType::Sequence);
      for (const auto& e : n) out.push_back(without_marks(e));
      return out;
    }
    case YAML::NodeType::Map: {
      YAML::Node out(YAML::NodeType::Map);
      for (const auto& kv : n) out[kv.first.Scalar()] = without_marks(kv.second);
      return out;
    }
    default: return YAML::Node(n.Type());
  }
}

}  // namespace

void Config::set(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError("--set '" + assignment + "': expected KEY=VALUE, e.g. scene.t=[-0.78,0,0.86]");
  const std::string key = assignment.substr(0, eq);
  YAML::Node value;
  try {
    value = without_marks(YAML::Load(assignment.substr(eq + 1)));
  } catch (const YAML::Exception& e) {
    throw InputError("--set '" + assignment + "': value is not valid YAML: " + e.msg);
  }
  sets_ = std::make_shared<std::vector<std::string>>(*sets_);  // not shared with a copy made before
  sets_->push_back(assignment);
  const auto parts = split_dots(key);
  // yaml-cpp nodes are handles: walking with operator[] on copies edits root_.
  YAML::Node cur = root_;
  for (size_t i = 0; i < parts.size(); ++i) {
    const bool last = i + 1 == parts.size();
    const std::string& p = parts[i];
    if (p.empty()) throw InputError("--set '" + assignment + "': empty key component");
    if (cur.IsSequence()) {
      const int idx = list_index(p);
      if (idx < 0 || idx >= static_cast<int>(cur.size()))
        throw InputError("--set '" + assignment + "': '" + p + "' is not an element of a list of " +
                         std::to_string(cur.size()));
      if (last) { cur[idx] = value; return; }
      YAML::Node next = cur[idx];
      cur.reset(next);
      continue;
    }
    if (cur.IsScalar())
      throw InputError("--set '" + assignment + "': '" + p + "' goes inside a value that is not a mapping");
    if (last) { cur[p] = value; return; }
    if (!cur[p] || cur[p].IsNull()) cur[p] = YAML::Node(YAML::NodeType::Map);
    YAML::Node next = cur[p];
    cur.reset(next);
  }
}

ConfigSection Config::section(const std::string& key) const {
  std::string path;
  YAML::Node n = root_;
  for (const auto& p : split_dots(key)) {
    path = path.empty() ? p : path + "." + p;
    if (!n.IsMap() || !n[p]) return ConfigSection(YAML::Node(YAML::NodeType::Map), path, name_, sets_);
    YAML::Node next = n[p];
    n.reset(next);
  }
  if (!n.IsMap()) {
    if (n.IsNull()) return ConfigSection(YAML::Node(YAML::NodeType::Map), path, name_, sets_);
    throw InputError(name_ + ":" + std::to_string(n.Mark().line + 1) + ": key '" + path +
                     "': expected a mapping, got " + describe(n));
  }
  return ConfigSection(n, path, name_, sets_);
}

std::string Config::locate(const std::string& message) const {
  const size_t colon = message.find(": ");
  const std::string key = message.substr(0, colon);
  const size_t dot = key.rfind('.');
  if (colon == std::string::npos || dot == std::string::npos || key.find(' ') != std::string::npos) return message;
  const ConfigSection sec = section(key.substr(0, dot));
  const std::string leaf = key.substr(dot + 1);
  return sec.has(leaf) ? sec.where(leaf) + message.substr(colon) : message;
}

ConfigSection Config::root() const { return ConfigSection(root_, "", name_, sets_); }

std::string Config::dump() const {
  YAML::Emitter e;
  e << root_;
  return std::string(e.c_str()) + "\n";
}

ConfigSection::ConfigSection(YAML::Node node, std::string path, std::string file,
                             std::shared_ptr<const std::vector<std::string>> sets)
    : node_(node), path_(std::move(path)), file_(std::move(file)), sets_(std::move(sets)) {}

YAML::Node ConfigSection::value(const std::string& key) const {
  if (!node_.IsMap()) return YAML::Node();
  return node_[key];
}

bool ConfigSection::has(const std::string& key) const {
  const YAML::Node v = value(key);
  return v.IsDefined() && !v.IsNull();
}

namespace {

// The last --set assignment that gave `full_key`: its own key, a mapping
// above it, or (for an unknown key's parent) a key inside it.
std::string assignment_of(const std::vector<std::string>* sets, const std::string& full_key) {
  if (!sets) return "";
  auto within = [](const std::string& inner, const std::string& outer) {
    return inner == outer || (inner.size() > outer.size() && inner.compare(0, outer.size(), outer) == 0 &&
                              inner[outer.size()] == '.');
  };
  for (auto it = sets->rbegin(); it != sets->rend(); ++it) {
    const std::string key = it->substr(0, it->find('='));
    if (within(full_key, key) || within(key, full_key)) return *it;
  }
  return "";
}

}  // namespace

// Where a node came from: the file and its line; a node without a line in
// a config read from a file, or in the defaults, came from --set (a config
// built in code, the Python module's keyword options, is named alone).
std::string ConfigSection::origin(const YAML::Node& n, const std::string& full_key) const {
  if (n.Mark().line >= 0) return file_ + ":" + std::to_string(n.Mark().line + 1);
  const std::string a = assignment_of(sets_.get(), full_key);
  const std::string set = a.empty() ? "--set" : "--set '" + a + "'";
  if (file_ == "<defaults>") return set;
  if (!a.empty() || node_.Mark().line >= 0 || file_.find('.') != std::string::npos) return file_ + " (from " + set + ")";
  return file_;
}

std::string ConfigSection::where(const std::string& key) const {
  const std::string full = path_.empty() ? key : path_ + "." + key;
  const YAML::Node v = value(key);
  return (v.IsDefined() ? origin(v, full) : file_) + ": key '" + full + "'";
}

void ConfigSection::fail(const std::string& key, const std::string& expected) const {
  throw InputError(where(key) + ": expected " + expected + ", got " + describe(value(key)));
}

ConfigSection ConfigSection::child(const std::string& key) const {
  const std::string full = path_.empty() ? key : path_ + "." + key;
  YAML::Node v = value(key);
  if (!v.IsDefined() || v.IsNull()) return ConfigSection(YAML::Node(YAML::NodeType::Map), full, file_, sets_);
  if (!v.IsMap()) fail(key, "a mapping");
  return ConfigSection(v, full, file_, sets_);
}

double ConfigSection::require_double(const std::string& key) const {
  if (!has(key)) throw InputError(file_ + ": missing required key '" + (path_.empty() ? key : path_ + "." + key) + "' (a number)");
  return get_double(key, 0.0);
}

double ConfigSection::get_double(const std::string& key, double fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  double d = 0;
  if (!v.IsScalar()) fail(key, "a number");
  try {
    d = v.as<double>();
  } catch (const YAML::Exception&) {
    fail(key, "a number");
  }
  if (!std::isfinite(d)) fail(key, "a finite number");
  return d;
}

long ConfigSection::get_int(const std::string& key, long fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  if (!v.IsScalar()) fail(key, "an integer");
  try {
    return v.as<long>();
  } catch (const YAML::Exception&) {
    fail(key, "an integer");
  }
}

int ConfigSection::get_int32(const std::string& key, int fallback) const {
  const long v = get_int(key, fallback);
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    fail(key, "an integer in [" + std::to_string(std::numeric_limits<int>::min()) + ", " +
                  std::to_string(std::numeric_limits<int>::max()) + "]");
  return int(v);
}

bool ConfigSection::get_bool(const std::string& key, bool fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  if (!v.IsScalar()) fail(key, "true or false");
  try {
    return v.as<bool>();
  } catch (const YAML::Exception&) {
    fail(key, "true or false");
  }
}

std::string ConfigSection::get_string(const std::string& key, const std::string& fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  if (!v.IsScalar()) fail(key, "a string");
  return v.Scalar();
}

std::string ConfigSection::require_string(const std::string& key) const {
  if (!has(key)) throw InputError(file_ + ": missing required key '" + (path_.empty() ? key : path_ + "." + key) + "' (a string)");
  return get_string(key, "");
}

std::vector<double> ConfigSection::get_doubles(const std::string& key, size_t count,
                                               std::vector<double> fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  const std::string expected = count > 0 ? "a list of " + std::to_string(count) + " numbers" : "a list of numbers";
  if (!v.IsSequence() || (count > 0 && v.size() != count)) fail(key, expected);
  std::vector<double> out;
  for (const auto& e : v) {
    // Which element is wrong: "1e999" (out of range) reads as well-formed.
    const std::string bad = " (element " + std::to_string(out.size() + 1) + ", " + describe(e) + ", is not a finite number)";
    try {
      out.push_back(e.as<double>());
    } catch (const YAML::Exception&) {
      fail(key, expected + bad);
    }
    if (!std::isfinite(out.back())) fail(key, expected + bad);
  }
  return out;
}

std::vector<double> ConfigSection::require_doubles(const std::string& key, size_t count) const {
  if (!has(key))
    throw InputError(file_ + ": missing required key '" + (path_.empty() ? key : path_ + "." + key) + "' (a list of " +
                     std::to_string(count) + " numbers)");
  return get_doubles(key, count, {});
}

std::vector<std::string> ConfigSection::get_strings(const std::string& key, std::vector<std::string> fallback) const {
  if (!has(key)) return fallback;
  const YAML::Node v = value(key);
  if (v.IsScalar()) return {v.Scalar()};
  if (!v.IsSequence()) fail(key, "a string or a list of strings");
  std::vector<std::string> out;
  for (const auto& e : v) {
    if (!e.IsScalar()) fail(key, "a list of strings");
    out.push_back(e.Scalar());
  }
  return out;
}

void ConfigSection::check_keys(const std::vector<std::string>& allowed) const {
  if (!node_.IsMap()) return;
  for (const auto& kv : node_) {
    const std::string k = kv.first.Scalar();
    if (std::find(allowed.begin(), allowed.end(), k) != allowed.end()) continue;
    std::string best;
    size_t best_d = 1000;
    for (const auto& a : allowed) {
      const size_t d = edit_distance(k, a);
      if (d < best_d) best_d = d, best = a;
    }
    const std::string full = path_.empty() ? k : path_ + "." + k;
    std::string msg = origin(kv.first, full) + ": unknown key '" + full + "'";
    if (!best.empty()) msg += "; did you mean '" + best + "'?";
    std::string all;
    for (const auto& a : allowed) all += (all.empty() ? "" : ", ") + a;
    msg += " (valid: " + all + ")";
    throw InputError(msg);
  }
}

}  // namespace iic
