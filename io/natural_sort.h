#pragma once
// File lists in the order people number them: "frame2" before "frame10".
#include <string>
#include <vector>

namespace iic {

// Digit runs compare by value, the rest character by character.
bool natural_less(const std::string& a, const std::string& b);

// The paths matching a shell pattern (*, ?, [...]), in natural order; a
// pattern without wildcards is returned as it is (whether or not it exists,
// so that a missing file is reported by whoever reads it). Throws InputError
// when a pattern with wildcards matches nothing.
std::vector<std::string> expand_glob(const std::string& pattern);

}  // namespace iic
