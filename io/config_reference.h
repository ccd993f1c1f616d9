#pragma once
// The key reference of the scene and run files (docs/config.md, written by
// `iic config --reference`). Each library that reads a section states its
// keys once, as KeyDocs whose defaults come from its own default-constructed
// options; its `keys()` (what check_keys accepts) is derived from them, so
// the reference, the parser's key list and the defaults cannot disagree.
#include <string>
#include <vector>

namespace iic {

struct KeyDoc {
  std::string key;
  std::string type;           // "int", "number", "bool", "string", "[number, number]", ...
  std::string default_value;  // as text, from the default-constructed options ("" = none)
  std::string meaning;
};

struct SectionDoc {
  std::string name;     // the section's key in the file ("dip")
  std::string summary;  // one sentence: what the section configures
  std::vector<KeyDoc> keys;
};

std::vector<std::string> key_names(const std::vector<KeyDoc>& keys);

// Defaults as text: shortest form that reads back as the same value.
std::string default_text(double v);
std::string default_text(int v);
std::string default_text(long v);
std::string default_text(unsigned long v);
std::string default_text(unsigned long long v);
std::string default_text(bool v);
std::string default_text(const std::string& v);
std::string default_text(const std::vector<double>& v);

// Markdown: a title, then one table per section (key | type | default | meaning).
std::string reference_markdown(const std::vector<SectionDoc>& sections);

}  // namespace iic
