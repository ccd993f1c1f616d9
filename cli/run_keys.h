#pragma once
// The sections of a scene/run file (`iic run`) that the CLI itself reads,
// and the whole key reference (`iic config --reference`, docs/config.md).
#include <vector>

#include "io/config_reference.h"

namespace iic::cli {

const SectionDoc& input_section();        // input: where the data come from
const SectionDoc& frontend_section();     // frontend: frames -> autocorrelation
const SectionDoc& glint_section();        // glint: read out without phase retrieval
const SectionDoc& simulate_section();     // simulate: a known object's speckle
const SectionDoc& reconstruct_section();  // reconstruct: which methods

// Every section of a run file, in the order of the pipeline.
std::vector<SectionDoc> run_file_sections();

}  // namespace iic::cli
