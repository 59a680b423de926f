// Mesh simplification (meshoptimizer): fewer triangles for meshes whose exact shape does not matter, such as
// distractors. The vertex buffer is kept; only the index buffer of each sub-mesh shrinks.
#pragma once

#include <cstddef>

#include "yk6d/model/mesh.hpp"

namespace yk6d::model {

// Returns a copy with at most about `max_triangles` triangles (no change if it already has fewer), collapsing
// edges while the geometric error stays below `max_error` x the mesh extent.
Mesh simplified(const Mesh& mesh, std::size_t max_triangles, float max_error = 0.02f);

}  // namespace yk6d::model
