#include "geometry/gripper.h"

#include <cmath>

#include "geometry/error.h"

namespace tongs {

void HandGeometry::Validate(std::string_view prefix) const {
  TONGS_CHECK(finger_width_m > 0 && std::isfinite(finger_width_m), prefix, "finger_width_m must be > 0, got ",
              finger_width_m);
  TONGS_CHECK(outer_diameter_m > 2 * finger_width_m && std::isfinite(outer_diameter_m), prefix,
              "outer_diameter_m must be > 2 * finger_width_m, got ", outer_diameter_m);
  TONGS_CHECK(depth_m > 0 && std::isfinite(depth_m), prefix, "depth_m must be > 0, got ", depth_m);
  TONGS_CHECK(height_m > 0 && std::isfinite(height_m), prefix, "height_m must be > 0, got ", height_m);
  TONGS_CHECK(init_bite_m >= 0 && init_bite_m <= depth_m, prefix, "init_bite_m must be in [0, depth_m], got ",
              init_bite_m);
  TONGS_CHECK(palm_thickness_m >= 0 && std::isfinite(palm_thickness_m), prefix,
              "palm_thickness_m must be >= 0, got ", palm_thickness_m);
}

void GripperConfig::Validate(std::string_view prefix) const {
  hand.Validate(std::string(prefix) + "hand.");
}

HandGeometry HandGeometryFor(GripperModel model) {
  HandGeometry h;  // GPD defaults
  switch (model) {
    case GripperModel::kGpdParallel:
      break;
    case GripperModel::kRobotiq2F85:
      h.finger_width_m = 0.01;
      h.outer_diameter_m = 0.085 + 2 * 0.01;
      h.depth_m = 0.045;
      h.height_m = 0.011;
      h.init_bite_m = 0.01;
      h.palm_thickness_m = 0.03;
      break;
    case GripperModel::kRobotiq3FPinch:
      h.finger_width_m = 0.03;
      h.outer_diameter_m = 0.155 + 2 * 0.03;
      h.depth_m = 0.06;
      h.height_m = 0.035;
      h.init_bite_m = 0.01;
      h.palm_thickness_m = 0.05;
      break;
  }
  return h;
}

double FingerPlacementOffset(const HandGeometry& hand, int j, int n) {
  const double span = hand.placement_span_m();
  if (n <= 1) return 0.0;
  if (j == n - 1) return span;
  return static_cast<double>(j) * (span / static_cast<double>(n - 1));
}

HandVolumes MakeHandVolumes(const HandGeometry& hand, double o, double top, double reach) {
  const double fw = hand.finger_width_m, h = hand.height_m;
  // GPD finger_hand.cpp arithmetic: left finger at (o - outer) + fw, its inner face + fw.
  const double left_lo = (o - hand.outer_diameter_m) + fw, left_hi = left_lo + fw;
  const double bottom = top - hand.depth_m;
  const float far = static_cast<float>(reach + 1.0);
  const float zl = static_cast<float>(-h), zh = static_cast<float>(h);
  auto box = [](float x0, float x1, float y0, float y1, float z0, float z1) {
    HandBox b;
    b.lo[0] = x0; b.hi[0] = x1; b.lo[1] = y0; b.hi[1] = y1; b.lo[2] = z0; b.hi[2] = z1;
    return b;
  };
  HandVolumes v;
  const float t = static_cast<float>(top), b = static_cast<float>(bottom);
  v.left_finger = box(-far, t, static_cast<float>(left_lo), static_cast<float>(left_hi), zl, zh);
  v.right_finger = box(-far, t, static_cast<float>(o), static_cast<float>(o + fw), zl, zh);
  v.palm = box(-far, b, -far, far, zl, zh);
  v.closing = box(b, t, static_cast<float>(left_hi), static_cast<float>(o), zl, zh);
  v.palm_body = box(static_cast<float>(bottom - hand.palm_thickness_m), b, static_cast<float>(left_lo),
                    static_cast<float>(o + fw), zl, zh);
  return v;
}

}  // namespace tongs
