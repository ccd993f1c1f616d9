#pragma once
// The self-supervised reconstruction reads its network's output as a
// torus: the latent image is the output circularly shifted so that the
// image's circular centre of mass sits in the middle. The loss sees the
// latent's linear (zero-padded) autocorrelation, so an object the network
// draws across the output's edge would otherwise be cut in two there; for
// an object nearly as wide as the latent (the real short-exposure
// estimates' bar fills 54 of 64 columns) the cut is a local minimum the
// fit does not leave. Shifted back to the middle, the object is whole
// (dip.torus; docs/real-data.md, "The latent read as a torus").
#include <cstdint>
#include <utility>
#include <vector>

namespace iic {

// The shift along one axis (to add to a circular shift of the profile's
// array) that moves the profile's circular centre of mass to its middle,
// (n - 1) / 2, or the point opposite that centre where this leaves the
// lighter edge (an object's two heavy ends further apart than half the
// profile put the circular mean in the gap between them); 0 when the
// chosen point is less than a pixel from the middle, so a centred object
// is not moved back and forth by rounding, and 0 when the profile has no
// centre (uniform, empty or not finite).
int64_t recentring_shift(const std::vector<double>& profile);

// The same for a row-major n x n image, rows and columns apart:
// {row shift, column shift}.
std::pair<int64_t, int64_t> recentring_shifts(const double* image, int n);

}  // namespace iic
