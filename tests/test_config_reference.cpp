// The key reference (docs/config.md): every documented default is what the
// parser reads back, and the committed file is what the code says.
#include <gtest/gtest.h>

#include <string>

#include "io/config.h"
#include "io/config_reference.h"
#include "physics/condition.h"
#include "physics/scene.h"
#include "recon/dip.h"
#include "recon/hio.h"
#include "test_util.h"

using namespace iic;

namespace {

// "section:\n  key: default\n..." for every key that has a default.
Config defaults_file(const std::string& section, const std::vector<KeyDoc>& keys) {
  std::string yaml = section + ":\n";
  for (const auto& k : keys)
    if (!k.default_value.empty()) yaml += "  " + k.key + ": " + k.default_value + "\n";
  return Config::from_string(yaml, section + "-defaults.yaml");
}

}  // namespace

// Every documented default reads back as itself; and since a key the
// parser ignored would read back as the struct's default too, every numeric
// key is also set to another value, which must show in the options read.
template <class Options, class Read>
void expect_documented_keys_read(const std::string& section, Read read) {
  const std::vector<KeyDoc>& documented = Options::reference();
  const auto parsed = Options::describe(read(defaults_file(section, documented).section(section)));
  ASSERT_EQ(documented.size(), parsed.size());
  for (size_t i = 0; i < documented.size(); ++i)
    EXPECT_EQ(documented[i].default_value, parsed[i].default_value) << section << "." << documented[i].key;
  std::string yaml = section + ":\n";
  for (const auto& k : documented)
    if (k.type == "int" || k.type == "number") yaml += "  " + k.key + ": " + k.default_value + "1\n";
  const auto changed = Options::describe(read(Config::from_string(yaml).section(section)));
  for (size_t i = 0; i < documented.size(); ++i)
    if (documented[i].type == "int" || documented[i].type == "number") {
      EXPECT_NE(changed[i].default_value, documented[i].default_value)
          << section << "." << documented[i].key << " is documented but not read";
    }
}

TEST(ConfigReference, EveryDocumentedKeyIsReadAndItsDefaultReadsBackAsItself) {
  expect_documented_keys_read<DipOptions>("dip", dip_options_from_config);
  expect_documented_keys_read<HioOptions>("hio", hio_options_from_config);
  expect_documented_keys_read<ConditionOptions>("condition", condition_options_from_config);
}

TEST(ConfigReference, SceneDefaultsAreAValidScene) {
  std::vector<KeyDoc> keys;
  for (const auto& k : scene_reference())
    if (k.key != "vd_extent") keys.push_back(k);  // sensor_extent or vd_extent, not both
  EXPECT_NO_THROW(scene_from_config(defaults_file("scene", keys).section("scene")));
}

TEST(ConfigReference, DefaultsPrintAsTheShortestTextThatReadsBack) {
  EXPECT_EQ(default_text(1e-2), "0.01");
  EXPECT_EQ(default_text(532e-9), "5.32e-07");
  EXPECT_EQ(default_text(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(default_text(std::vector<double>{-0.78, 0, 0.86}), "[-0.78, 0, 0.86]");
  EXPECT_EQ(default_text(true), "true");
  const std::string md = reference_markdown({{"s", "A section.", {{"k", "string", "a|b", "x | y"}}}});
  EXPECT_NE(md.find("| `k` | string | `a\\|b` | x \\| y |"), std::string::npos) << md;
}

TEST(ConfigReference, DocsConfigMdIsWhatTheCodeSays) {
  const std::string committed = iic::test::read_file(std::string(IIC_SOURCE_DIR) + "/docs/config.md");
  const auto generated = iic::test::run_iic("config --reference");
  ASSERT_EQ(generated.code, 0) << generated.out;
  EXPECT_EQ(generated.out, committed) << "docs/config.md is out of date: build/bin/iic config --reference > docs/config.md";
}
