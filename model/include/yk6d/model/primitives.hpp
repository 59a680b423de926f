// Closed primitive shapes (box, cylinder, cone, ellipsoid) as textured meshes: procedural distractors, the
// "flying distractors" of domain randomisation. Compact things that are not the target, in more shapes and
// textures than a folder of CAD models holds.
#pragma once

#include <Eigen/Core>
#include <string>

#include "yk6d/model/mesh.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::model {

enum class Primitive { Box, Cylinder, Cone, Ellipsoid };
inline constexpr int kNumPrimitives = 4;
const char* primitiveName(Primitive p);

// A closed `shape` centred on the origin whose 3D box is `size` metres along x, y, z (the cylinder and cone
// have their axis along y), with outward normals, uv over each face or around the axis, and one material that
// samples `texture` (untextured grey when it is empty). `segments` (>= 3) sets the tessellation of the curved
// shapes. The model's box is exactly [-size/2, size/2]; its diameter is measured on the vertices.
Model makePrimitive(Primitive shape, const Eigen::Vector3d& size, Texture texture = {}, int segments = 24);

}  // namespace yk6d::model
