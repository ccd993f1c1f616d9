// iic config --reference: every key of the scene/run files, as Markdown
// (docs/config.md is this output; a test holds the two equal).
#include <iostream>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/run_keys.h"

namespace iic::cli {

int cmd_config(int argc, char** argv) {
  cxxopts::Options o("iic config", "The scene/run file reference: every key, its type, default and meaning.");
  add_common_options(o, false);
  o.add_options()("reference", "print the key reference as Markdown (docs/config.md)");
  const auto r = parse(o, argc, argv);
  if (r.count("help")) return std::cout << o.help(), 0;
  if (!r.count("reference")) {
    std::cerr << "iic config: nothing to do: give --reference (iic config --help)\n";
    return 2;
  }
  std::cout << reference_markdown(run_file_sections());
  return 0;
}

}  // namespace iic::cli
