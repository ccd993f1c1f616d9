#pragma once
// The U-Net's layer table and library versions without LibTorch in the
// caller's headers (for `iic net` and the run records).
#include <string>

namespace iic {

// Layer table and parameter count of the default U-Net for an N x N input.
std::string describe_unet(int size, int in_channels = 32, const std::string& output = "sigmoid");

// The oneDNN library the convolutions run on, e.g. "2.6.3" (net/onednn_conv.h).
std::string onednn_version();

}  // namespace iic
