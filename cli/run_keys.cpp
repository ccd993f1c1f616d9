#include "cli/run_keys.h"

#include "cli/simulation.h"
#include "physics/condition.h"
#include "physics/frontend.h"
#include "physics/scene.h"
#include "recon/dip.h"
#include "recon/hio.h"

namespace iic::cli {

const SectionDoc& input_section() {
  static const SectionDoc s = {
      "input",
      "Measured data, when there is no `simulate:` section: exactly one of `autocorr` and `frames`.",
      {{"autocorr", "path", "", "an autocorrelation image (TIFF, PNG, ...): the front end is skipped"},
       {"roi", "string", "", "x,y,w,h: the part of `autocorr` (or of every frame) to use"},
       {"frames", "list of paths", "", "camera frames (multi-page TIFFs, images or folders of them): the front end runs"},
       {"dark", "path", "", "a dark frame, or a dark stack or folder (averaged), subtracted from every frame (cropped to `roi`)"},
       {"truth", "path", "", "a known object: the reconstructions are registered to it and scored"}}};
  return s;
}

const SectionDoc& frontend_section() {
  const FrontEndOptions d;
  static const SectionDoc s = {
      "frontend",
      "The speckle front end: frames -> sub-images -> ensemble power spectrum -> autocorrelation.",
      {{"subimage", "int", "simulate.subimage, else " + default_text(d.subimage), "sub-image size S (px): non-overlapping S x S tiles"},
       {"crop", "int", "0", "> 0: crop the autocorrelation to this size (0: none; conditioning finds the support)"},
       {"fft_plan", "string", default_text(d.fft_plan), "FFTW planner: estimate, measure or patient"}}};
  return s;
}

const SectionDoc& glint_section() {
  static const SectionDoc s = {
      "glint",
      "A point reflector on the object: its cross term with the object is the object itself, read out of the "
      "autocorrelation without phase retrieval.",
      {{"readout", "string", "auto", "auto (when a glint position is known), true or false"},
       {"position", "[int, int]", "", "the glint's position in the object (px); a simulated glint object gives its own"}}};
  return s;
}

const SectionDoc& simulate_section() {
  const SimulationSetup d;
  static const SectionDoc s = {
      "simulate",
      "A known object's speckle frames, in place of measured data (the truth is known, so errors are reported).",
      {{"object", "string", default_text(d.object), "a glyph name (`iic run --help` lists them) or an image file"},
       {"size", "int", default_text(d.size), "glyph grid (px)"},
       {"pitch", "number (m)", default_text(d.pitch), "> 0: albedo pixel pitch on the object; the truth is its predicted image through scene:"},
       {"subimage", "int", default_text(d.sim.subimage), "simulated sub-image size S (>= 2 x the object)"},
       {"tiles", "[int, int]", default_text(std::vector<double>{double(d.sim.tiles_x), double(d.sim.tiles_y)}),
        "sub-images per frame [across, down]"},
       {"frames", "int", default_text(d.sim.frames), "frames (realizations = frames x tiles)"},
       {"photons", "number", default_text(d.sim.photons), "mean photons per pixel (0: no shot noise)"},
       {"read_noise", "number", default_text(d.sim.read_noise), "Gaussian read noise (counts)"},
       {"bit_depth", "int", default_text(d.sim.bit_depth), "quantise and clip to this many bits (0: keep floats)"},
       {"seed", "int", default_text(d.sim.seed), "seeds the speckle and the noise"}}};
  return s;
}

const SectionDoc& reconstruct_section() {
  static const SectionDoc s = {
      "reconstruct",
      "Phase retrieval from the autocorrelation.",
      {{"methods", "list of strings", "[hio, dip]", "hio, dip, auto (both, then the better on held-out lags) or both"},
       {"condition", "bool", "true", "condition the autocorrelation first (the condition: section)"}}};
  return s;
}

std::vector<SectionDoc> run_file_sections() {
  return {
      {"scene", "The geometry (paper Sec. 2): optics, the object's position t and pose R.", scene_reference()},
      simulate_section(),
      input_section(),
      frontend_section(),
      glint_section(),
      reconstruct_section(),
      {"condition", "Conditioning of the autocorrelation (docs/conditioning.md): each step runs where the data show its defect.",
       ConditionOptions::reference()},
      {"dip", "The self-supervised reconstruction (docs/reconstruction.md).", DipOptions::reference()},
      {"hio", "The HIO baseline (Fienup), also the DIP's polish.", HioOptions::reference()},
  };
}

}  // namespace iic::cli
