// BOP-style object symmetries (models_info.json: symmetries_discrete, symmetries_continuous) and their
// expansion into a finite set of model-frame transforms, as bop_toolkit's get_symmetry_transformations does.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "yk6d/geometry/pose.hpp"

namespace yk6d::geometry {

struct ContinuousSymmetry {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();     // model frame, unit
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();    // a point on the axis, metres
};

struct Symmetries {
  std::vector<Pose> discrete;                 // each maps the model onto itself (identity not listed)
  std::vector<ContinuousSymmetry> continuous;

  bool empty() const { return discrete.empty() && continuous.empty(); }
  // All symmetry transforms including the identity; a continuous symmetry is sampled so that a point at
  // distance max_radius from the axis moves at most max_step (metres) between samples (bop_toolkit uses
  // 1% of the diameter via its 'max_sym_disc_step').
  std::vector<Pose> transforms(double max_radius, double max_step) const;
};

}  // namespace yk6d::geometry
