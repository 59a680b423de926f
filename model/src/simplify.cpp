#include "yk6d/model/simplify.hpp"

#include <meshoptimizer.h>

namespace yk6d::model {

Mesh simplified(const Mesh& mesh, std::size_t max_triangles, float max_error) {
  const std::size_t tris = mesh.triangleCount();
  if (max_triangles == 0 || tris <= max_triangles) return mesh;
  Mesh out = mesh;
  out.indices.clear();
  out.submeshes.clear();
  const double keep = static_cast<double>(max_triangles) / static_cast<double>(tris);
  for (const SubMesh& sm : mesh.submeshes) {
    const std::size_t target = std::max<std::size_t>(3, static_cast<std::size_t>(sm.index_count * keep) / 3 * 3);
    std::vector<unsigned int> dst(sm.index_count);
    const std::size_t n = meshopt_simplify(dst.data(), mesh.indices.data() + sm.first_index, sm.index_count,
                                           mesh.positions.front().data(), mesh.positions.size(), sizeof(Eigen::Vector3f),
                                           target, max_error, /*options=*/0, /*result_error=*/nullptr);
    SubMesh s = sm;
    s.first_index = static_cast<std::uint32_t>(out.indices.size());
    s.index_count = static_cast<std::uint32_t>(n);
    out.indices.insert(out.indices.end(), dst.begin(), dst.begin() + static_cast<std::ptrdiff_t>(n));
    if (n > 0) out.submeshes.push_back(s);
  }
  return out;
}

}  // namespace yk6d::model
