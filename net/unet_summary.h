#pragma once
// The U-Net's layer table without LibTorch in the caller's headers (for `iic net`).
#include <string>

namespace iic {

// Layer table and parameter count of the default U-Net for an N x N input.
std::string describe_unet(int size, int in_channels = 32, const std::string& output = "sigmoid");

}  // namespace iic
