// Summary statistics shared by check-labels, eval and validation (one definition, so their figures agree).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace yk6d {

// The median; the mean of the two middle values for an even count (as numpy.median), 0 when empty.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t m = v.size() / 2;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(m);
  std::nth_element(v.begin(), mid, v.end());
  const double hi = *mid;
  if (v.size() % 2) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), mid));  // nth_element left the lower half before mid
}

}  // namespace yk6d
