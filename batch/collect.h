#pragma once
// `iic batch collect DIR`: one table of every item of a batch, done or not
// (DIR/batch.csv, batch.json, batch.md) and a montage of the
// reconstructions done so far (DIR/montage.png).
#include <string>

#include <nlohmann/json.hpp>

namespace iic {

struct CollectSummary {
  int items = 0, done = 0, failed = 0, pending = 0;
};

// Reads DIR/items.json and each item's folder; writes the four files atomically.
CollectSummary collect_batch(const std::string& batch_dir);

}  // namespace iic
