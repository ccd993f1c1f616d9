#include "batch/manifest.h"

#include <filesystem>
#include <map>
#include <set>

#include "io/natural_sort.h"
#include "io/config.h"
#include "io/error.h"

namespace fs = std::filesystem;

namespace iic {

std::string item_name_from(const std::string& path) {
  std::string stem = fs::path(path).stem().string();
  for (char& c : stem)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_')) c = '_';
  if (stem.size() > kMaxItemName - 10) stem.resize(kMaxItemName - 10);
  if (!stem.empty() && stem[0] == '.') stem[0] = '_';  // "..", ".hidden"
  return stem.empty() ? std::string("item") : stem;
}

std::string unsafe_name_reason(const std::string& name) {
  if (name.empty()) return "it is empty";
  if (name.size() > kMaxItemName) return "it is " + std::to_string(name.size()) + " bytes long (at most " +
                                         std::to_string(kMaxItemName) + ")";
  if (name.find('/') != std::string::npos || name.find('\\') != std::string::npos) return "it holds a path separator";
  if (name.find("..") != std::string::npos) return "it holds '..'";
  if (name[0] == '.') return "it starts with a dot";
  for (const char c : name)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return "it holds a control character";
  return "";
}

namespace {

std::string resolve(const std::string& path, const fs::path& dir) {
  const fs::path p(path);
  return p.is_absolute() || dir.empty() ? path : (dir / p).string();
}

// A manifest's own name, checked: the item's folder must stay inside the batch's.
std::string checked_name(const ConfigSection& e) {
  const std::string name = e.get_string("name", "");
  const std::string why = unsafe_name_reason(name);
  if (!why.empty())
    e.fail("name", "a plain folder name (no '/', no '..', no leading dot or control character, at most " +
                       std::to_string(kMaxItemName) + " bytes); '" + name + "' is refused: " + why);
  return name;
}

// Unique names: a second "F" becomes "F-2".
void make_names_unique(std::vector<BatchItem>& items) {
  std::map<std::string, int> seen;
  std::set<std::string> taken;
  for (auto& it : items) {
    const std::string base = it.name;
    int& k = seen[base];
    std::string name = ++k == 1 ? base : base + "-" + std::to_string(k);
    while (!taken.insert(name).second) name = base + "-" + std::to_string(++k);  // an explicit "F-2" exists
    it.name = name;
  }
}

std::vector<std::string> strings_of(const ConfigSection& s, const std::string& key) {
  if (!s.has(key)) return {};
  const YAML::Node n = s.node()[key];
  if (n.IsScalar()) return {n.as<std::string>()};
  return s.get_strings(key, {});
}

// One manifest entry: one item, or one per file its glob matches.
void add_entry(const ConfigSection& e, const fs::path& dir, const std::vector<std::string>& batch_sets,
               std::vector<BatchItem>& items) {
  e.check_keys({"name", "autocorr", "frames", "config", "roi", "truth", "set"});
  int kinds = 0;
  for (const char* k : {"autocorr", "frames", "config"}) kinds += e.has(k) ? 1 : 0;
  if (kinds != 1) e.fail("autocorr", "exactly one of autocorr, frames or config");
  BatchItem proto;
  proto.roi = e.get_string("roi", "");
  if (e.has("truth")) proto.truth = resolve(e.get_string("truth", ""), dir);
  proto.sets = batch_sets;
  for (const auto& s : strings_of(e, "set")) proto.sets.push_back(s);
  if (e.has("frames")) {
    proto.kind = "frames";
    for (const auto& p : strings_of(e, "frames"))
      for (const auto& f : expand_glob(resolve(p, dir))) proto.inputs.push_back(f);
    proto.name = e.has("name") ? checked_name(e) : item_name_from(proto.inputs.front());
    items.push_back(proto);
    return;
  }
  proto.kind = e.has("autocorr") ? "autocorr" : "config";
  const std::vector<std::string> files = expand_glob(resolve(e.get_string(proto.kind, ""), dir));
  if (files.size() > 1 && e.has("name")) e.fail("name", "no name for a pattern that matches several files");
  for (const auto& f : files) {
    BatchItem it = proto;
    it.inputs = {f};
    it.name = e.has("name") ? checked_name(e) : item_name_from(f);
    items.push_back(it);
  }
}

}  // namespace

Manifest load_manifest(const std::string& path) {
  const Config c = Config::load(path);
  const ConfigSection root = c.root();
  root.check_keys({"base", "set", "items"});
  const fs::path dir = fs::path(path).parent_path();
  Manifest m;
  if (root.has("base")) {
    const YAML::Node b = c.node()["base"];
    if (b.IsScalar()) m.base = Config::load(resolve(b.as<std::string>(), dir)).node();
    else if (b.IsMap()) m.base = b;
    else root.fail("base", "a run file's path, or its sections as a mapping");
  }
  const std::vector<std::string> sets = strings_of(root, "set");
  const YAML::Node items = c.node()["items"];
  if (!items || !items.IsSequence() || items.size() == 0) root.fail("items", "a non-empty list of items");
  for (size_t k = 0; k < items.size(); ++k) {
    if (!items[k].IsMap()) root.fail("items", "item " + std::to_string(k + 1) + " to be a mapping (autocorr: ...)");
    add_entry(ConfigSection(items[k], "items[" + std::to_string(k) + "]", c.name()), dir, sets, m.items);
  }
  make_names_unique(m.items);
  return m;
}

Manifest manifest_from_inputs(const std::vector<std::string>& patterns, const std::string& roi,
                              const std::vector<std::string>& sets, YAML::Node base) {
  if (patterns.empty()) throw InputError("batch: no inputs given (--inputs PATH_OR_GLOB... or --manifest FILE)");
  Manifest m;
  m.base = base;
  for (const auto& p : patterns)
    for (const auto& f : expand_glob(p)) {
      BatchItem it;
      it.kind = "autocorr", it.inputs = {f}, it.roi = roi, it.sets = sets, it.name = item_name_from(f);
      m.items.push_back(it);
    }
  make_names_unique(m.items);
  return m;
}

}  // namespace iic
