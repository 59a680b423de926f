// Measures a model's symmetries instead of trusting a declaration: turns about the box axes (X, Y, Z through the
// box centre, the re-centred origin, as models.json declares them), scored on surface samples by geometry and by
// colour (textures, materials, vertex colours): a box with a printed label is not symmetric.
#pragma once

#include <string>
#include <vector>

#include "yk6d/model/model.hpp"

namespace yk6d::model {

// A turned sample matches when the other sampling has a sample within `match_distance` of the diameter and of
// about its colour; a turn's score is the share of samples that find no match, above the identity's (two
// independent samplings of the same surface). A share, not a mean distance: a small feature that moves (a nose,
// a printed logo) counts by its area, undiluted.
struct SymmetryFinderOptions {
  int samples = 40000;            // surface samples per set (area-weighted)
  double match_distance = 0.02;   // fraction of the diameter
  double match_colour = 0.15;     // mean |RGB| difference (0..1)
  double exact_mismatch = 0.01;   // exact: at most 1% of the surface finds no match
  double near_mismatch = 0.06;    // near (a training hint, never scored): at most 6%
  unsigned seed = 1;
};

enum class SymmetryVerdict { None, Near, Exact };
const char* symmetryVerdictName(SymmetryVerdict v);  // "-", "near", "exact"

// One measured turn: `angle_deg` about `axis`.
struct SymmetryTurn {
  char axis = 'X';          // 'X', 'Y' or 'Z'
  double angle_deg = 0;
  double mismatch = 0;      // share of the surface without a match, above the baseline
  double geometry = 0;      // mean nearest distance above the baseline's, fraction of the diameter (shape only)
  SymmetryVerdict verdict = SymmetryVerdict::None;
};

// What one axis has, at one level: continuous, a discrete order (turns of 360 / order), or nothing (order 1).
struct AxisSymmetry {
  char axis = 'X';
  bool continuous = false;
  int order = 1;
};

struct SymmetryReport {
  double baseline_mismatch = 0;  // identity: share of samples without a match in the other sampling
  double baseline_geometry = 0;  // identity: mean nearest distance between the two samplings, fraction of the diameter
  std::vector<SymmetryTurn> turns;
  std::vector<AxisSymmetry> exact;  // axes with an exact symmetry (a continuous one first)
  std::vector<AxisSymmetry> near;   // axes with only a near one
  // The models.json keys to declare it (one line of JSON members, no braces): symmetry_type / symmetry_axis /
  // symmetry_order for the exact part, symmetry_hint for the near one; "symmetry_type": "none" when neither.
  std::string models_json;
};

SymmetryReport findSymmetries(const Model& m, const SymmetryFinderOptions& opts = {});

}  // namespace yk6d::model
