// Conventions shared by every part of yk6d. Written once here; docs/conventions.md repeats them in prose.
//
//  * Units: metres in memory. Millimetres appear only inside BOP files (read/written by generator/).
//  * Camera frame: OpenCV. x right, y down, z forward (out of the lens). Depth = z in metres.
//  * Pose: (R_m2c, t_m2c) maps a model point to the camera frame: p_cam = R_m2c * p_model + t_m2c.
//  * Pixels: the centre of pixel (col u, row v) is at continuous image coordinate (u, v).
//    Pixel (0, 0) covers [-0.5, 0.5] x [-0.5, 0.5]. Projection: u = fx X/Z + s Y/Z + cx, v = fy Y/Z + cy.
//  * Keypoints: 9 per object. Corner i (0..7) of the model's axis-aligned 3D box (model frame) has
//    x = max if (i & 1) else min, y = max if (i & 2) else min, z = max if (i & 4) else min.
//    Keypoint 8 is the model origin, which sits at the box centre once a model is re-centred (as BOP models are).
#pragma once

namespace yk6d::geometry {

inline constexpr int kNumCorners = 8;
inline constexpr int kNumKeypoints = 9;  // 8 box corners + centre
inline constexpr int kCentreKeypoint = 8;

inline constexpr double kMetresPerMillimetre = 1e-3;
inline constexpr double kMillimetresPerMetre = 1e3;

}  // namespace yk6d::geometry
