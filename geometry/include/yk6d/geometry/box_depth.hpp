// Depth from a detection box, given the rotation: how far along the ray through the object's centre pixel the
// model, turned by R_m2c, must be to project to a box that wide and that high (Mousavian et al.'s Deep3DBox fits
// the translation to the 2D box the same way). Apparent size gives the depth once the orientation is known, so
// this is a second path beside the depth head, which regresses toward its range's middle when unsure.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "yk6d/geometry/camera.hpp"

namespace yk6d::geometry {

// The model's extreme points along `directions` directions spread over the sphere (a Fibonacci lattice),
// without repeats: under any projection of points in front of the camera the silhouette's extremes lie on the
// convex hull, and these are the vertices that matter (1024 directions, ~6° apart: a smooth object's extent
// within 0.5%), at most a few hundred instead of a mesh's thousands.
std::vector<Eigen::Vector3d> supportPoints(const std::vector<Eigen::Vector3d>& pts_model, int directions = 1024);

struct BoxDepth {
  double from_width = 0;   // metres; 0 where it cannot be solved (a zero-width projection, a degenerate box)
  double from_height = 0;
  // A visible box (occlusion, the image border) is never larger than the whole silhouette's, so each of the
  // two depths is an upper bound on the true one: the smaller is the tighter; 0 when neither exists.
  double bound() const;
};

// z such that the points R_m2c * pts_model + z * ray (ray = K^-1 [centre, 1], so t_z = z) project to a box
// of width `w_px` (and, separately, height `h_px`), pixels of `cam`. Solved by a fixed-point iteration on
// z <- z * width(z) / w_px from `z0` (metres, > 0): the projected width goes as 1 / z.
BoxDepth depthFromBoxSize(const Eigen::Matrix3d& R_m2c, const std::vector<Eigen::Vector3d>& pts_model,
                          const Eigen::Vector2d& centre_px, double w_px, double h_px, const PinholeCamera& cam, double z0);

}  // namespace yk6d::geometry
