#pragma once
// The imaging operator's figures as JSON: what `iic resolution --json`
// prints and summary.json and the Python module hold.
#include <nlohmann/json.hpp>

#include <string>

#include "physics/rectify.h"
#include "physics/scene.h"

namespace iic {

// dx_m, dy_m, cutoff_*_lp_per_mm (null when unresolvable, with a note),
// jacobian_px_per_m, brace terms: what `iic resolution --json` prints.
nlohmann::json resolution_json(const Scene& s);

// A rectified reconstruction in summary.json (iic rectify, iic run's
// rectify stage): its file, pitch, size, extent and resolution in mm, what
// fell outside, the reference point, the notes.
nlohmann::json rectified_json(const Rectified& r, const std::string& file);

}  // namespace iic
