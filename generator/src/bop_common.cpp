// BOP file and folder names (bop.hpp): six-digit zero-padded ids, as bop_toolkit writes them.
#include <cstdio>
#include <string>

#include "yk6d/generator/bop.hpp"

namespace yk6d::generator::bop {

namespace {

std::string sixDigits(int id) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06d", id);
  return buf;
}

}  // namespace

std::string sceneDirName(int scene_id) { return sixDigits(scene_id); }

std::string imageStem(int im_id) { return sixDigits(im_id); }

std::string maskName(int im_id, int gt_index) { return sixDigits(im_id) + "_" + sixDigits(gt_index) + ".png"; }

}  // namespace yk6d::generator::bop
