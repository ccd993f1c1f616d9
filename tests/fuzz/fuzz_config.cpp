// libFuzzer target: the YAML config reader and its typed accessors must
// turn any input into values or an InputError, never a crash.
#include <cstddef>
#include <cstdint>
#include <string>

#include "io/config.h"
#include "io/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    iic::Config c = iic::Config::from_string(text, "fuzz.yaml");
    const iic::ConfigSection s = c.section("scene");
    s.get_doubles("t", 3, {});
    s.get_double("wavelength", 0);
    s.get_int("n", 0);
    s.get_bool("b", false);
    s.get_strings("methods", {});
    s.check_keys({"t", "wavelength", "n", "b", "methods"});
    c.set("scene.t.x=" + text.substr(0, 16));
    (void)c.dump();
  } catch (const iic::InputError&) {
  }
  return 0;
}
