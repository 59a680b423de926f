// Rotation maths on tensors for the network: the 9D -> SO(3) projection and the geodesic distance.
// (geometry/so3.hpp holds the same on Eigen types; tests compare the two.)
#pragma once

#include <torch/torch.h>

namespace yk6d::trainer {

// Closest rotation to each 3x3 matrix (special orthogonal Procrustes): M = U S V^T, R = U diag(1, 1, det(U V^T)) V^T.
// m: (N, 3, 3) or (N, 9) row-major. Differentiable; the backward pass uses the polar-factor derivative, whose
// only denominators are s_i + s_j (never s_i - s_j), so the gradient stays finite when singular values coincide
// (M = identity, the head's initial output) and is clamped where M is nearly rank-deficient.
torch::Tensor svdToRotation(const torch::Tensor& m);

// Geodesic angle between rotations (radians, [0, pi]): atan2(|vee(R_rel - R_rel^T)| / 2, (tr R_rel - 1) / 2)
// with R_rel = R_a^T R_b. Equals arccos((tr - 1) / 2) but keeps finite gradients at 0 and pi.
torch::Tensor geodesicDistance(const torch::Tensor& R_a, const torch::Tensor& R_b);

}  // namespace yk6d::trainer
