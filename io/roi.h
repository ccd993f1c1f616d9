#pragma once
#include <optional>
#include <string>

#include <opencv2/core.hpp>

namespace iic {

// Parses "x,y,w,h" (pixels, x = column of the left edge). Throws InputError.
cv::Rect parse_roi(const std::string& text);

// Crops `img` to `roi` (a copy), checking that it lies inside; `what` names
// the source in the error message.
cv::Mat crop_to_roi(const cv::Mat& img, const std::optional<cv::Rect>& roi, const std::string& what);

// The rectangle `roi` selects in an image of `size` (the whole image where
// none is given), checked as above without the image's pixels.
cv::Rect roi_rect(cv::Size size, const std::optional<cv::Rect>& roi, const std::string& what);

// The same check, but a view into `img` (no copy).
cv::Mat roi_view(const cv::Mat& img, const std::optional<cv::Rect>& roi, const std::string& what);

}  // namespace iic
