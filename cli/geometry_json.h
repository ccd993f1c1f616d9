#pragma once
#include <nlohmann/json.hpp>

#include "physics/scene.h"

namespace iic::cli {

// dx_m, dy_m, cutoff_*_lp_per_mm (null when unresolvable, with a note),
// jacobian_px_per_m, brace terms: what `iic resolution --json` prints.
nlohmann::json resolution_json(const Scene& s);

}  // namespace iic::cli
