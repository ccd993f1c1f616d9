#pragma once
// Test objects drawn by family and seed, so that a benchmark or a test
// covers objects no default was chosen on: glyph (a stroke glyph of any
// script at a random size and place), points (3-50 points of unequal
// brightness), texture (a grey, smoothly textured ellipse), bars (a bar
// target at a random pitch and angle), glints (a glyph with one or two faint
// point glints far from it), parts (two or three separate pieces). Values
// 0..1, CV_64FC1, size x size; the same (family, seed, size) gives the same
// object everywhere.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

cv::Mat draw_object(const std::string& family, uint64_t seed, int size);
const std::vector<std::string>& drawn_families();

// "drawn-FAMILY-SEED" (e.g. drawn-points-17): true and the parts, for
// render_glyph and the config's object names.
bool parse_drawn_name(const std::string& name, std::string& family, uint64_t& seed);

}  // namespace iic
