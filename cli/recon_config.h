#pragma once
// Maps the reconstruct / dip / hio / condition sections of a config onto a
// ReconstructSetup (shared by reconstruct, compare-losses and run).
#include "io/config.h"
#include "recon/pipeline.h"

namespace iic::cli {

// Sections: reconstruct {methods, condition}, dip {...}, hio {...}, condition {...}.
ReconstructSetup reconstruct_setup_from_config(const Config& c);

}  // namespace iic::cli
