#pragma once
// What `iic batch` runs: a list of items, each one `iic run` of its own
// folder. A manifest (YAML) names them:
//
//   base: base.yaml            # optional: a run file without a source
//                              # (dip:, hio:, condition:, reconstruct: ...),
//                              # or the same as an inline mapping
//   set: [dip.iterations=800]  # optional: overrides for every item
//   items:
//     - autocorr: "data/*.png" # a glob: one item per file, natural order
//       roi: 0,0,127,127
//     - frames: [stack.tiff]   # camera frames: the front end runs
//       name: stack            # optional; default: the input's file name
//     - config: scene.yaml     # a whole run file (base is not used)
//       set: [simulate.seed=2] # optional: overrides for this item
//
// Relative paths are relative to the manifest's folder.
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace iic {

struct BatchItem {
  std::string name;                 // unique; the item's folder under DIR/items
  std::string kind;                 // "autocorr", "frames" or "config"
  std::vector<std::string> inputs;  // the autocorrelation, the frames, or the run file
  std::string roi;                  // x,y,w,h or empty
  std::string truth;                // a true image, or empty
  std::vector<std::string> sets;    // the batch's overrides, then the item's own
};

struct Manifest {
  YAML::Node base;  // the run file every autocorr/frames item starts from (a mapping; may be empty)
  std::vector<BatchItem> items;
};

// Throws InputError naming the file, the item and the field.
Manifest load_manifest(const std::string& path);

// The --inputs form: one autocorrelation item per file (globs expanded),
// every item with the same roi and overrides.
Manifest manifest_from_inputs(const std::vector<std::string>& patterns, const std::string& roi,
                              const std::vector<std::string>& sets, YAML::Node base);

// A folder name from a path: its file name without extension, characters
// other than letters, digits, '.', '-' and '_' replaced by '_', a leading
// dot by '_', at most kMaxItemName - 10 bytes (room for a "-2" suffix).
// Always a name that unsafe_name_reason accepts.
std::string item_name_from(const std::string& path);

// Why `name` cannot name an item's folder, or "" if it can: empty, a path
// separator, "..", a leading dot, a control character, more than
// kMaxItemName bytes. A manifest's own `name:` that fails is an error naming
// its line; names made from file names are made safe (item_name_from).
std::string unsafe_name_reason(const std::string& name);
inline constexpr size_t kMaxItemName = 200;

}  // namespace iic
