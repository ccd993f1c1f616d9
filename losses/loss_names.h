#pragma once
// The loss registry's names and descriptions without LibTorch in the caller.
#include <string>
#include <vector>

namespace iic {

std::vector<std::string> loss_names();
// One line per loss: "name  description".
std::string loss_descriptions();

}  // namespace iic
