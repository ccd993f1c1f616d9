#include "io/roi.h"

#include <sstream>
#include <vector>

#include "io/error.h"

namespace iic {

cv::Rect parse_roi(const std::string& text) {
  std::vector<int> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      v.push_back(std::stoi(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw InputError("--roi '" + text + "': expected four integers x,y,w,h");
    }
  }
  if (v.size() != 4) throw InputError("--roi '" + text + "': expected four integers x,y,w,h");
  if (v[0] < 0 || v[1] < 0 || v[2] <= 0 || v[3] <= 0)
    throw InputError("--roi '" + text + "': x,y must be >= 0 and w,h > 0");
  return {v[0], v[1], v[2], v[3]};
}

cv::Rect roi_rect(cv::Size size, const std::optional<cv::Rect>& roi, const std::string& what) {
  if (!roi) return cv::Rect(cv::Point(0, 0), size);
  const cv::Rect r = *roi;
  if (r.x + r.width > size.width || r.y + r.height > size.height) {
    std::ostringstream m;
    m << what << ": ROI " << r.x << "," << r.y << "," << r.width << "," << r.height
      << " lies outside the " << size.width << " x " << size.height << " image";
    throw InputError(m.str());
  }
  return r;
}

cv::Mat roi_view(const cv::Mat& img, const std::optional<cv::Rect>& roi, const std::string& what) {
  return roi ? img(roi_rect(img.size(), roi, what)) : img;
}

cv::Mat crop_to_roi(const cv::Mat& img, const std::optional<cv::Rect>& roi, const std::string& what) {
  return roi ? roi_view(img, roi, what).clone() : img;
}

}  // namespace iic
