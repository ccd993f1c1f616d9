// iic: indirect imaging correlography. A thin dispatcher (after COLMAP's
// table of subcommands); the work lives in the libraries.

#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include <cxxopts.hpp>
#include <yaml-cpp/exceptions.h>

#include "cli/commands.h"
#include "cli/common.h"
#include "io/error.h"
#include "io/heap_reuse.h"
#include "io/interrupt.h"

namespace {

struct Subcommand {
  const char* name;
  int (*run)(int, char**);
  const char* summary;
  bool torch = true;  // runs LibTorch (false: its thread pool is never started)
};

const std::vector<Subcommand>& table() {
  using namespace iic::cli;
  static const std::vector<Subcommand> t = {
      {"run", cmd_run, "the main job: a whole scene end to end (simulate / front end / reconstruct / report)"},
      {"resolution", cmd_resolution, "resolution dx, dy and cutoffs of a scene (Eqs. 11-12); --sweep for a plot", false},
      {"map-points", cmd_map_points, "where object points land in the reconstruction (Eqs. 4-10)", false},
      {"predict", cmd_predict, "the predicted (foreshortened) image of an albedo and its autocorrelation", false},
      {"rectify", cmd_rectify, "a reconstruction mapped back to the object plane, in mm", false},
      {"simulate", cmd_simulate, "speckle frames of a known object", false},
      {"autocorr", cmd_autocorr, "front end: camera frames -> autocorrelation and power spectrum", false},
      {"condition", cmd_condition, "condition a measured autocorrelation (background, zero lag, lines, support)", false},
      {"reconstruct", cmd_reconstruct, "phase retrieval from an autocorrelation: --method hio|dip|both"},
      {"batch", cmd_batch, "many runs from a manifest or globs, resumable, sharded over a Slurm array; batch collect DIR: one table"},
      {"compare-losses", cmd_compare_losses, "the self-supervised reconstruction once per loss"},
      {"metrics", cmd_metrics, "registered error and SSIM of a reconstruction against a truth"},
      {"ssim", cmd_ssim, "SSIM of two images (Wang et al. 2004)"},
      {"net", cmd_net, "the U-Net's layer table and parameter count"},
      {"config", cmd_config, "the scene/run file reference: every key, its type, default and meaning", false},
  };
  return t;
}

void print_help() {
  std::cout << "iic - indirect imaging correlography: see hidden objects from laser speckle on a wall\n\n"
               "usage: iic <subcommand> [options]    (iic <subcommand> --help for its options)\n\n"
               "subcommands:\n";
  for (const auto& s : table()) {
    std::string n = s.name;
    n.resize(16, ' ');
    std::cout << "  " << n << s.summary << "\n";
  }
  std::cout << "\nglobal: iic --version | iic --help\n";
}

void print_version() {
  const auto v = iic::cli::version_info();
  std::cout << "iic " << v["iic"].get<std::string>() << "\n"
            << "  LibTorch " << v["libtorch"].get<std::string>() << "\n"
            << "  OpenCV   " << v["opencv"].get<std::string>() << "\n"
            << "  FFTW     " << v["fftw"].get<std::string>() << "\n"
            << "  threads  " << v["threads"].get<int>() << " (of " << v["hardware_threads"].get<unsigned>() << " hardware)\n";
}

}  // namespace

int main(int argc, char** argv) {
  // Freed buffers stay in the heap: a U-Net step reuses them (README, "Runtime set-up").
  iic::keep_freed_memory_for_reuse();
  iic::install_interrupt_handler();

  if (argc < 2) {
    print_help();
    return 2;
  }
  const std::string first = argv[1];
  if (first == "-h" || first == "--help" || first == "help") {
    print_help();
    return 0;
  }
  if (first == "--version" || first == "version") {
    iic::cli::set_command_uses_torch(true);
    print_version();
    return 0;
  }
  for (const auto& s : table()) {
    if (first != s.name) continue;
    std::string prog = std::string("iic ") + s.name;
    std::vector<char*> args(argv + 1, argv + argc);
    args[0] = prog.data();
    try {
      // LibTorch's pool sized to the cores (--threads overrides), only where the command uses it.
      iic::cli::set_command_uses_torch(s.torch);
      return s.run(int(args.size()), args.data());
    } catch (const iic::InputError& e) {
      std::cerr << "iic " << s.name << ": error: " << e.what() << "\n";
      return 2;
    } catch (const YAML::Exception& e) {
      std::cerr << "iic " << s.name << ": error: config: " << e.what() << "\n";
      return 2;
    } catch (const cxxopts::exceptions::exception& e) {
      std::cerr << "iic " << s.name << ": error: " << e.what() << "\n";
      return 2;
    } catch (const std::exception& e) {
      std::cerr << "iic " << s.name << ": failed: " << e.what() << "\n";
      return 1;
    }
  }
  std::cerr << "iic: unknown subcommand '" << first << "' (see 'iic --help')\n";
  return 2;
}
