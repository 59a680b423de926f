// The head's feature strides: pixels per grid cell on P3, P4 and P5. Input sizes are multiples of the largest.
#pragma once

#include <array>

namespace yk6d::trainer {

inline constexpr std::array<int, 3> kStrides = {8, 16, 32};
inline constexpr int kMaxStride = kStrides.back();

}  // namespace yk6d::trainer
