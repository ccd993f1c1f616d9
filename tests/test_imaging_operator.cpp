// The imaging operator (Eqs. 3-12) against closed forms and its own exact form.
#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "io/config.h"
#include "io/error.h"
#include "physics/glyphs.h"
#include "physics/imaging_operator.h"
#include "physics/autocorr.h"
#include "physics/predict.h"
#include "physics/rectify.h"
#include "recon/hio.h"
#include "recon/metrics.h"

using namespace iic;

namespace {
Scene frontal(double z = 1.0) {
  Scene s;
  s.t = {0, 0, z};
  s.R = Eigen::Matrix3d::Identity();
  return s;
}
}  // namespace

TEST(ImagingOperator, FrontalOnAxisResolutionIsDiffractionLimit) {
  const Scene s = frontal(1.3);
  const Resolution r = resolution(s);
  EXPECT_NEAR(r.x.d_m, s.wavelength * 1.3 / (s.sensor_extent.x() / s.pupil_magnification), 1e-15);
  EXPECT_NEAR(r.y.d_m, s.wavelength * 1.3 / (s.sensor_extent.y() / s.pupil_magnification), 1e-15);
  EXPECT_NEAR(r.x.cutoff_lp_per_m, 1.0 / (2 * r.x.d_m), 1e-9);
  EXPECT_FALSE(r.x.mirrored);
}

TEST(ImagingOperator, JacobianReproducesEqs11And12AsAOnePixelStep) {
  Scene s;
  s.t = {-0.7, 0.2, 0.9};
  s.R = rotation_from_pose_deg(-30, 10, 5);
  const Eigen::Matrix2d J = jacobian_px_per_m(s);
  const Resolution r = resolution(s);
  // Moving dx along the object's x axis moves u by exactly one pixel (Eq. 11).
  EXPECT_NEAR(std::abs(map_point_first_order(s, r.x.d_m, 0).x()), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(map_point_first_order(s, 0, r.y.d_m).y()), 1.0, 1e-12);
  // And the brace terms are Eq. 11's and (t_y-corrected) Eq. 12's.
  const double tn2 = s.t.squaredNorm();
  const auto& R = s.R;
  const double bx = R(0, 0) - s.t.x() * (s.t.x() * R(0, 0) + s.t.y() * R(1, 0) + s.t.z() * R(2, 0)) / tn2;
  const double by = R(1, 1) - s.t.y() * (s.t.x() * R(0, 1) + s.t.y() * R(1, 1) + s.t.z() * R(2, 1)) / tn2;
  EXPECT_NEAR(r.x.brace, bx, 1e-15);
  EXPECT_NEAR(r.y.brace, by, 1e-15);
  EXPECT_NEAR(J(0, 0), s.vd_extent().x() / s.wavelength * bx / s.t.norm(), 1e-6);
}

TEST(ImagingOperator, FirstOrderAgreesWithExactToSecondOrder) {
  Scene s;
  s.t = {-0.78, 0.1, 0.86};
  s.R = rotation_from_pose_deg(-25, 8, 0);
  double prev = 0;
  for (int k = 0; k < 4; ++k) {
    // Object half-size (m). Eq. 8's n-hat adds a third-order term with a
    // large 1 / m_p^2 coefficient, so second order is clean below ~5 mm.
    const double size = 0.004 / std::pow(2.0, k);
    double worst = 0;
    for (double fx : {-1.0, 0.0, 1.0})
      for (double fy : {-1.0, 0.0, 1.0}) {
        const Eigen::Vector2d e = map_point_exact(s, fx * size, fy * size), f = map_point_first_order(s, fx * size, fy * size);
        worst = std::max(worst, (e - f).norm());
      }
    if (k > 0) {
      const double ratio = prev / worst;
      EXPECT_GT(ratio, 3.5) << "size " << size;  // ~4x per halving: second order
      EXPECT_LT(ratio, 4.5) << "size " << size;
    }
    prev = worst;
  }
  EXPECT_LT(prev, 0.01);  // at 0.5 mm the two differ by a hundredth of a pixel
}

TEST(ImagingOperator, SymmetricScenesGiveSymmetricResults) {
  Scene a, b;
  a.t = {-0.6, 0, 0.9};
  b.t = {0.6, 0, 0.9};
  a.R = rotation_from_pose_deg(-20, 0, 0);
  b.R = rotation_from_pose_deg(20, 0, 0);
  const Resolution ra = resolution(a), rb = resolution(b);
  EXPECT_NEAR(ra.x.d_m, rb.x.d_m, 1e-15);
  EXPECT_NEAR(ra.y.d_m, rb.y.d_m, 1e-15);
  const Eigen::Vector2d pa = map_point_exact(a, 0.01, 0.004), pb = map_point_exact(b, -0.01, 0.004);
  EXPECT_NEAR(pa.x(), -pb.x(), 1e-9);
  EXPECT_NEAR(pa.y(), pb.y(), 1e-9);
}

TEST(ImagingOperator, EdgeOnIsUnresolvableNotNaN) {
  Scene s = frontal(1.0);
  s.R = rotation_from_pose_deg(90, 0, 0);  // object x axis along z: seen edge-on
  const Resolution r = resolution(s);
  EXPECT_FALSE(r.x.resolvable);
  EXPECT_TRUE(std::isinf(r.x.d_m));
  EXPECT_EQ(r.x.cutoff_lp_per_m, 0.0);
  EXPECT_TRUE(r.y.resolvable);
  EXPECT_TRUE(std::isfinite(r.y.d_m));
}

TEST(ImagingOperator, MirroredAxisHasPositiveResolution) {
  Scene s = frontal(1.0);
  s.R = rotation_from_pose_deg(180, 0, 0);  // back side: x mirrored
  s.t = {0.1, 0, 1.0};
  const Resolution r = resolution(s);
  EXPECT_TRUE(r.x.mirrored);
  EXPECT_GT(r.x.d_m, 0.0);
}

TEST(ImagingOperator, InvalidScenesAreErrors) {
  Scene s = frontal(1.0);
  s.t = {0, 0, 0};
  EXPECT_THROW(resolution(s), InputError);
  s = frontal(1.0);
  s.t = {0.1, 0, -0.5};
  EXPECT_THROW(resolution(s), InputError);  // behind the wall
  s = frontal(1.0);
  s.wavelength = 0;
  EXPECT_THROW(resolution(s), InputError);
  s = frontal(1.0);
  s.pupil_magnification = -0.1;
  EXPECT_THROW(resolution(s), InputError);
  s = frontal(1.0);
  s.R(0, 1) = 0.3;
  EXPECT_THROW(resolution(s), InputError);  // not orthonormal
  s = frontal(1.0);
  s.R(0, 0) = -1;
  EXPECT_THROW(resolution(s), InputError);  // reflection
}

TEST(ImagingOperator, PrintedEq12CoincidesWithCorrectedFormWhenTyIsZero) {
  Scene s;
  s.t = {-0.78, 0, 0.86};
  // t_y = 0 and a yaw-only pose (r12 = r32 = 0), as in the paper's experiments.
  s.R = rotation_from_pose_deg(-30, 0, 0);
  EXPECT_NEAR(brace_y(s), brace_y_as_printed(s), 1e-15);
  // Off the camera's height, or pitched, the printed t_x form is wrong.
  s.t = {-0.78, 0.3, 0.86};
  EXPECT_GT(std::abs(brace_y(s) - brace_y_as_printed(s)), 1e-3);
  s.t = {-0.78, 0, 0.86};
  s.R = rotation_from_pose_deg(-30, 15, 0);
  EXPECT_GT(std::abs(brace_y(s) - brace_y_as_printed(s)), 1e-3);
}

TEST(ImagingOperator, PoseAnglesFollowTheStatedConvention) {
  const Eigen::Matrix3d R = rotation_from_pose_deg(30, 0, 0);
  // Positive yaw turns the object's +x axis towards -z.
  EXPECT_NEAR(R(0, 0), std::cos(M_PI / 6), 1e-15);
  EXPECT_NEAR(R(2, 0), -std::sin(M_PI / 6), 1e-15);
  const Eigen::Matrix3d P = rotation_from_pose_deg(0, 30, 0);
  EXPECT_NEAR(P(2, 1), std::sin(M_PI / 6), 1e-15);  // pitch tilts +y towards +z
  const Eigen::Matrix3d all = rotation_from_pose_deg(20, 30, 40);
  EXPECT_NEAR((all.transpose() * all - Eigen::Matrix3d::Identity()).norm(), 0, 1e-14);
  EXPECT_NEAR(all.determinant(), 1, 1e-14);
}

TEST(ImagingOperator, Fig6PoseReproducesTheExtentRatio) {
  Scene s;  // defaults: the paper's optics, t = [-0.78, 0, 0.86]
  const auto yaws = yaw_for_extent_ratio(s, 61.0 / 85.0);
  ASSERT_EQ(yaws.size(), 2u);
  for (double y : yaws) {
    s.R = rotation_from_pose_deg(y, 0, 0);
    const Eigen::Matrix2d J = jacobian_px_per_m(s);
    EXPECT_NEAR(std::abs(J(0, 0) / J(1, 1)), 61.0 / 85.0, 1e-9);
  }
  // Facing the VD (yaw ~ -42.2) foreshortens least; neither root is that.
  EXPECT_LT(yaws[0], -42.2);
  EXPECT_GT(yaws[1], -42.2);
}

TEST(ImagingOperator, SceneFromConfigAcceptsEitherExtentAndPoseForm) {
  const Config a = Config::from_string(
      "scene:\n  vd_extent: [0.0075, 0.0075]\n  pupil_magnification: 0.1\n  t: [-0.5, 0, 1]\n  pose_deg: [-20, 0, 0]\n", "a.yaml");
  const Scene s = scene_from_config(a.section("scene"));
  EXPECT_NEAR(s.sensor_extent.x(), 0.00075, 1e-15);
  EXPECT_NEAR(s.R(0, 0), std::cos(20 * M_PI / 180), 1e-15);
  const Config b = Config::from_string("scene:\n  R: [1, 0, 0, 0, 1, 0, 0, 0.5, 1]\n", "b.yaml");
  EXPECT_THROW(scene_from_config(b.section("scene")), InputError);
  const Config c = Config::from_string("scene:\n  sensor_extent: [1e-3, 1e-3]\n  vd_extent: [1e-2, 1e-2]\n", "c.yaml");
  EXPECT_THROW(scene_from_config(c.section("scene")), InputError);
  const Config d = Config::from_string("scene:\n  t: [0, 0]\n", "d.yaml");
  EXPECT_THROW(scene_from_config(d.section("scene")), InputError);
}

TEST(PredictImage, FrontalOnAxisObjectIsOnlyScaled) {
  const Scene s = frontal(1.0);
  const cv::Mat albedo = cv::Mat::ones(32, 32, CV_64F);
  const double pitch = 20e-6;
  const Prediction p = predict_image(s, albedo, pitch);
  const Eigen::Matrix2d J = jacobian_px_per_m(s);
  // Extents scale by J (diagonal, equal) and energy is conserved.
  EXPECT_NEAR(J(0, 1), 0.0, 1e-9);
  EXPECT_NEAR(p.extent_u_px / p.extent_v_px, 1.0, 0.05);
  EXPECT_NEAR(cv::sum(p.image)[0], cv::sum(albedo)[0], 1e-6 * cv::sum(albedo)[0]);
  EXPECT_TRUE(p.warnings.empty());
}

TEST(PredictImage, OffAxisObjectIsForeshortened) {
  Scene s;
  s.t = {-0.78, 0, 0.86};
  s.R = rotation_from_pose_deg(-27.9, 0, 0);
  cv::Mat square = cv::Mat::ones(40, 40, CV_64F);
  const Prediction p = predict_image(s, square, 100e-6);
  EXPECT_NEAR(p.extent_u_px / p.extent_v_px, 61.0 / 85.0, 0.01);
  const Prediction e = predict_image(s, square, 100e-6, PredictOptions{true, 0, 2});
  EXPECT_NEAR(e.extent_u_px, p.extent_u_px, 0.05);
}

TEST(PredictImage, LargeObjectWarns) {
  const Scene s = frontal(0.2);
  const Prediction p = predict_image(s, cv::Mat::ones(10, 10, CV_64F), 5e-3, PredictOptions{true, 64, 1});
  EXPECT_FALSE(p.warnings.empty());
}

namespace {
Scene tilted() {
  Scene s;
  s.t = {-0.78, 0, 0.86};
  s.R = rotation_from_pose_deg(-27.9, 0, 0);
  return s;
}

// Extent (metres) of an albedo's pixels above half its peak.
std::pair<double, double> albedo_extent_m(const cv::Mat& a, double pitch) {
  cv::Mat nz;
  double peak;
  cv::minMaxLoc(a, nullptr, &peak);
  cv::findNonZero(a >= 0.5 * peak, nz);
  const cv::Rect box = cv::boundingRect(nz);
  return {box.width * pitch, box.height * pitch};
}
}  // namespace

// Frontal and on axis the operator only scales: rectified at the pitch of
// one reconstruction pixel, a reconstruction comes back as itself.
TEST(Rectify, AnOnAxisSceneGivesTheReconstructionItself) {
  const Scene s = frontal(1.0);
  cv::Mat recon = cv::Mat::zeros(41, 41, CV_64F);
  render_glyph("latin-F", 21).copyTo(recon(cv::Rect(10, 10, 21, 21)));
  const Rectified r = rectify(s, recon);
  const Eigen::Matrix2d J = jacobian_px_per_m(s);
  EXPECT_NEAR(r.pitch_m * J(0, 0), 1.0, 1e-9);
  const Registration reg = register_to_truth(r.image, recon);
  EXPECT_LT(reg.error, 0.05);
  EXPECT_FALSE(reg.twin);
  EXPECT_EQ(r.beyond_validity, 0);
}

// iic predict of a tilted glyph of known size, rectified at the albedo's
// pitch, gives back the albedo (not its twin, not mirrored) and its size to
// within one resolution cell, by the exact map and by its first order.
TEST(Rectify, APredictedTiltedGlyphRectifiesToItsAlbedo) {
  const Scene s = tilted();
  const cv::Mat albedo = render_glyph("latin-F", 32);
  const double pitch = 400e-6;  // 2-3 reconstruction pixels per albedo pixel: well sampled
  const auto [ex, ey] = albedo_extent_m(albedo, pitch);
  for (bool exact : {true, false}) {
    PredictOptions po;
    po.exact = exact;
    po.supersample = 8;  // sub-points closer than a pixel of the prediction: no gaps in the splat
    const Prediction p = predict_image(s, albedo, pitch, po);
    RectifyOptions ro;
    ro.exact = exact, ro.pitch_m = pitch;
    // The object's centre where predict_image puts it: the grid's centre
    // pixel, the even albedo's centre on a pixel corner.
    ro.reference_px = {double(p.image.cols / 2), double(p.image.rows / 2)};
    ro.corner_reference = true;
    const Rectified r = rectify(s, p.image, ro);
    EXPECT_DOUBLE_EQ(r.centre_px.x, p.image.cols / 2);
    const Registration reg = register_to_truth(r.image, albedo);
    EXPECT_LT(reg.error, 0.05) << (exact ? "exact" : "first order");
    EXPECT_FALSE(reg.twin);
    EXPECT_NEAR(r.extent_x_m, ex, r.dx_m) << exact;
    EXPECT_NEAR(r.extent_y_m, ey, r.dy_m) << exact;
    // The prediction is foreshortened: its u extent is not the albedo's.
    EXPECT_LT(p.extent_u_px / p.extent_v_px, 0.8);
  }
}

// A glint fixes the shift a reconstruction is known up to: the predicted
// image of a glyph with a bright point, moved anywhere on a larger grid (as
// phase retrieval may return it), has its reference point found from the
// glint's known object-plane position to within the pixel the brightest
// pixel is rounded to, and rectifies to the albedo there, unshifted.
TEST(Rectify, AGlintFixesTheReferencePoint) {
  const Scene s = tilted();
  const double pitch = 400e-6;
  cv::Mat albedo = render_glyph("latin-F", 32);
  const cv::Point glint_px(28, 4);  // near a corner: far from the centroid
  albedo.at<double>(glint_px) = 4.0;
  // The albedo's centre is the corner between pixels 15 and 16 (even size).
  const cv::Point2d glint_m((glint_px.x + 0.5 - 16) * pitch, (16 - glint_px.y - 0.5) * pitch);
  PredictOptions po;
  po.supersample = 8;
  po.exact = true;  // the map rectify inverts
  const Prediction p = predict_image(s, albedo, pitch, po);
  const cv::Point2d true_centre(p.image.cols / 2, p.image.rows / 2);
  for (const cv::Point moved : {cv::Point(7, 3), cv::Point(0, 11), cv::Point(13, 13)}) {
    cv::Mat recon = cv::Mat::zeros(p.image.rows + 14, p.image.cols + 14, CV_64F);
    p.image.copyTo(recon(cv::Rect(moved, p.image.size())));
    RectifyOptions ro;
    ro.pitch_m = pitch, ro.corner_reference = true, ro.glint_m = glint_m;
    const Rectified r = rectify(s, recon, ro);
    EXPECT_NEAR(r.centre_px.x, true_centre.x + moved.x, 0.75) << moved;
    EXPECT_NEAR(r.centre_px.y, true_centre.y + moved.y, 0.75) << moved;
    // Sampled about that point, the rectified image is the albedo where it
    // belongs: the glint at its own pixel of the object-plane grid.
    cv::Point peak;
    cv::minMaxLoc(r.image, nullptr, nullptr, nullptr, &peak);
    const cv::Point2d peak_m((peak.x + 0.5 - r.image.cols / 2.0) * pitch, (r.image.rows / 2.0 - peak.y - 0.5) * pitch);
    EXPECT_NEAR(peak_m.x, glint_m.x, 1.01 * pitch) << moved;
    EXPECT_NEAR(peak_m.y, glint_m.y, 1.01 * pitch) << moved;
    EXPECT_LT(register_to_truth(r.image, albedo).error, 0.1) << moved;
  }
}

// The round trip through phase retrieval: the exact autocorrelation of a
// tilted bar's predicted image, HIO, rectify: the bar's size in metres
// within one resolution cell (the twin of a bar is a bar).
TEST(Rectify, ARoundTripThroughPhaseRetrievalRecoversTheObjectsSize) {
  const Scene s = tilted();
  cv::Mat albedo = cv::Mat::zeros(40, 40, CV_64F);
  albedo(cv::Rect(8, 14, 24, 12)).setTo(1.0);
  const double pitch = 150e-6;
  const auto [ex, ey] = albedo_extent_m(albedo, pitch);
  const Prediction p = predict_image(s, albedo, pitch);
  HioOptions ho;
  ho.starts = 4, ho.threads = 1;
  const HioSummary h = solve_hio(autocorrelation(p.image), ho);
  RectifyOptions ro;
  ro.exact = false;
  const Rectified r = rectify(s, h.best, ro);
  EXPECT_NEAR(r.extent_x_m, ex, r.dx_m);
  EXPECT_NEAR(r.extent_y_m, ey, r.dy_m);
}

TEST(Rectify, EdgeOnPosesAndBadPitchesAreErrors) {
  Scene edge = frontal(1.0);
  edge.R = rotation_from_pose_deg(90, 0, 0);  // the x axis along the line of sight
  const cv::Mat recon = cv::Mat::ones(9, 9, CV_64F);
  EXPECT_THROW(rectify(edge, recon), InputError);
  RectifyOptions bad;
  bad.pitch_m = -1e-6;
  EXPECT_THROW(rectify(frontal(1.0), recon, bad), InputError);
  bad.pitch_m = 1e-12;  // a grid of millions of pixels a side
  EXPECT_THROW(rectify(frontal(1.0), recon, bad), InputError);
}
