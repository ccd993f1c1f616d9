#pragma once
// Test objects: glyphs of several scripts drawn with strokes, and point
// objects, on an N x N grid. Used by the simulator, the tests and the benchmarks.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace iic {

// Names: latin-F, latin-N, latin-R, latin-5, greek-lambda, greek-sigma,
// cyrillic-zhe, cjk-wang, cjk-zhong, hebrew-shin, two-points, N-glint (an
// 'N' with a point glint, after the paper's Fig. 6), points-12 (a cloud of
// twelve points), grey-disc (a grey, smoothly textured disc) and F-glints (a
// binary 'F' with two glints of its own brightness in the corners), and
// drawn-FAMILY-SEED, an object drawn by family and seed (drawn_objects.h).
// The glyph fills about `fill` of the grid; values 0..1 (CV_64FC1).
cv::Mat render_glyph(const std::string& name, int size, double fill = 0.7);
const std::vector<std::string>& glyph_names();
// Every object name render_glyph knows, as one line for help and errors.
std::string object_names_text();
// Where render_glyph puts the glint of "N-glint" (column x, row y).
cv::Point glint_position(int size);

}  // namespace iic
