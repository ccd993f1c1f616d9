#pragma once
// Maps the reconstruct / dip / hio / condition sections of a config onto a
// ReconstructSetup (shared by reconstruct, compare-losses and run).
#include "io/config.h"
#include "recon/pipeline.h"

namespace iic::cli {

// Sections: reconstruct {methods, condition}, dip {...}, hio {...}, condition {...}.
ReconstructSetup reconstruct_setup_from_config(const Config& c);

// Every key of the dip, hio and condition sections into `c` with the value
// `s` ran with (defaults included), so that the config.yaml a run writes is
// the resolved config: read back, it runs the same reconstruction.
void resolve_solver_options(Config& c, const ReconstructSetup& s);

}  // namespace iic::cli
