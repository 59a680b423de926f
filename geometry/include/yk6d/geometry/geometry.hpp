// Umbrella header for yk6d's pose maths.
#pragma once

#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/box_depth.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/conventions.hpp"
#include "yk6d/geometry/depth.hpp"
#include "yk6d/geometry/inplane.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/geometry/symmetry.hpp"
