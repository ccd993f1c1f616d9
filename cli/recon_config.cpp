#include "cli/recon_config.h"

#include <algorithm>

#include "cli/run_keys.h"
#include "io/error.h"

namespace iic::cli {

ReconstructSetup reconstruct_setup_from_config(const Config& c) {
  ReconstructSetup s = solver_setup_from_config(c);
  const ConfigSection rs = c.section("reconstruct");
  rs.check_keys(key_names(reconstruct_section().keys));
  s.methods.clear();
  for (const auto& m : rs.get_strings("methods", {"hio", "dip"})) {
    if (m == "both") s.methods.insert(s.methods.end(), {"hio", "dip"});
    else if (m == "hio" || m == "dip" || m == "auto") s.methods.push_back(m);
    else rs.fail("methods", "a list of hio, dip, auto (or both)");
  }
  s.condition = rs.get_bool("condition", true);
  // The solvers' own checks now, before anything is written, against the
  // smallest autocorrelation every latent size given fits (the input's
  // size is checked when it is known); an error names where its value was given.
  const int N = std::max({64, s.dip.size, s.hio.size, s.dip.support_rows, s.dip.support_cols, s.hio.support_rows,
                          s.hio.support_cols});
  try {
    s.dip.validate(2 * N - 1);
    s.hio.validate(2 * N - 1);
  } catch (const InputError& e) {
    throw InputError(c.locate(e.what()));
  }
  return s;
}

void resolve_solver_options(Config& c, const ReconstructSetup& s) {
  auto put = [&](const std::string& section, const std::vector<KeyDoc>& keys) {
    for (const auto& k : keys)
      if (!k.default_value.empty()) c.set(section + "." + k.key + "=" + k.default_value);
  };
  put("dip", DipOptions::describe(s.dip));
  put("hio", HioOptions::describe(s.hio));
  put("condition", ConditionOptions::describe(s.condition_options));
  c.set(std::string("reconstruct.condition=") + (s.condition ? "true" : "false"));
}

}  // namespace iic::cli
