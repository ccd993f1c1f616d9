#include "physics/glint.h"

#include <opencv2/imgproc.hpp>

#include "io/error.h"

namespace iic {

GlintReadout glint_readout(const cv::Mat& A, std::optional<cv::Point> glint) {
  if (A.empty() || A.rows != A.cols || A.rows % 2 == 0)
    throw InputError("glint readout: expected a square, odd-sized, centred autocorrelation");
  const int N = (A.rows + 1) / 2, c = N - 1;
  GlintReadout out;
  if (glint) {
    if (glint->x < 0 || glint->y < 0 || glint->x >= N || glint->y >= N)
      throw InputError("glint.position: (" + std::to_string(glint->x) + ", " + std::to_string(glint->y) +
                       ") lies outside the " + std::to_string(N) + " x " + std::to_string(N) + " object grid");
    out.glint = *glint;
  } else {
    // Energy of A^2 in each candidate window, skipping the central region
    // |d| < N/2 where the object's own autocorrelation lies; an integral
    // image makes every window O(1).
    cv::Mat e = A.mul(A);
    const int r0 = std::max(1, N / 2);
    e(cv::Rect(c - r0 + 1, c - r0 + 1, 2 * r0 - 1, 2 * r0 - 1)) = 0.0;
    cv::Mat integ;
    cv::integral(e, integ, CV_64F);
    double best = -1;
    for (int gy = 0; gy < N; ++gy)
      for (int gx = 0; gx < N; ++gx) {
        const int y0 = c - gy, x0 = c - gx;  // window rows y0..y0+N-1
        const double s = integ.at<double>(y0 + N, x0 + N) - integ.at<double>(y0, x0 + N) - integ.at<double>(y0 + N, x0) +
                         integ.at<double>(y0, x0);
        if (s > best) best = s, out.glint = {gx, gy};
      }
    out.detected = true;
  }
  const int y0 = c - out.glint.y, x0 = c - out.glint.x;
  out.image = A(cv::Rect(x0, y0, N, N)).clone();
  // Lags within N/2 of zero (both axes) hold the glint's own peak and the
  // object's own autocorrelation, not the copy: drop them. A glint scene
  // puts the glint more than 1.5 object widths from the object, so the copy
  // lies outside (holography's separation condition).
  const int r0 = std::max(1, N / 2);
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x)
      if (std::abs(y - out.glint.y) < r0 && std::abs(x - out.glint.x) < r0) out.image.at<double>(y, x) = 0.0;
  out.image = cv::max(out.image, 0.0);
  return out;
}

}  // namespace iic
