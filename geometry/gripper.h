// Gripper models for candidate generation: a parallel-jaw hand in GPD's parameterisation
// (../shared/reference/gpd/SPEC.md (a)) and the finger / palm / closing volumes it sweeps, as
// axis-aligned boxes in the hand frame.
//
// Hand frame (GPD): x = approach, y = binormal (closing direction), z = hand axis (finger height),
// origin at the sample point. For finger placement j the fingers' inner faces are
// `inner_gap = outer_diameter - 2 finger_width` apart; placement j shifts the whole hand along y:
// o_j = j * (outer_diameter - finger_width) / (n - 1), left finger y in (o_j - s, o_j - s + fw),
// right finger y in (o_j, o_j + fw) with s = outer_diameter - finger_width (GPD SPEC (b),
// finger_hand.cpp). Fingertips at x = top, palm at x = bottom = top - depth.
//
// The three models (HandGeometryFor) approximate the real grippers by the same parallel-jaw
// envelope; their numbers are envelopes from the public datasheets, rounded up:
//  - kGpdParallel: GPD's default hand (cfg/hand_geometry.cfg), the baseline.
//  - kRobotiq2F85: 85 mm stroke, fingers ~10 mm thick, 22 mm wide pads (half extent 11 mm),
//    ~45 mm usable finger length from the palm.
//  - kRobotiq3FPinch: Robotiq 3-finger in pinch mode (HCR'18 Fig. 1a, precision grasps): finger A
//    opposes B and C, which close side by side; ~155 mm maximal pinch aperture, 30 mm finger
//    thickness, the B+C pair spans ~ 2 x 34 mm along the hand axis (half extent 35 mm), and the
//    distal phalanges give a ~ 60 mm grasping depth.
#pragma once

#include <string_view>

#include "geometry/config_fields.h"
#include "geometry/types.h"

namespace tongs {

enum class GripperModel { kGpdParallel, kRobotiq2F85, kRobotiq3FPinch };
inline constexpr EnumEntry<GripperModel> kGripperModelNames[] = {
    {"gpd_parallel", GripperModel::kGpdParallel},
    {"robotiq_2f85", GripperModel::kRobotiq2F85},
    {"robotiq_3f_pinch", GripperModel::kRobotiq3FPinch},
};

/// Parallel-jaw hand in GPD's parameterisation (SPEC (a)). Defaults: GPD's hand_geometry.cfg.
struct HandGeometry {
  double finger_width_m = 0.01;      ///< one finger's thickness along the closing axis [m]
  double outer_diameter_m = 0.12;    ///< outer span of the two fingers [m]; aperture = this - 2 fw
  double depth_m = 0.06;             ///< finger length along approach, palm to tip [m]
  double height_m = 0.02;            ///< HALF extent along the hand axis (GPD keeps |z| < 0.02) [m]
  double init_bite_m = 0.01;         ///< initial fingertip position past the sample [m]
  double palm_thickness_m = 0.02;    ///< palm box behind the fingers, for the support-plane test [m]

  double max_aperture_m() const { return outer_diameter_m - 2.0 * finger_width_m; }
  /// Span of the finger placements along y: s = outer_diameter - finger_width [m].
  double placement_span_m() const { return outer_diameter_m - finger_width_m; }

  template <class V>
  void VisitFields(V& v) {
    v("finger_width_m", finger_width_m);
    v("outer_diameter_m", outer_diameter_m);
    v("depth_m", depth_m);
    v("height_m", height_m);
    v("init_bite_m", init_bite_m);
    v("palm_thickness_m", palm_thickness_m);
  }
  void Validate(std::string_view prefix) const;
};

/// The preset dimensions of a gripper model (see the header comment for sources).
HandGeometry HandGeometryFor(GripperModel model);

struct GripperConfig {
  GripperModel model = GripperModel::kGpdParallel;  ///< which gripper the hand approximates
  HandGeometry hand = HandGeometryFor(GripperModel::kGpdParallel);  ///< its dimensions (overridable)

  template <class V>
  void VisitFields(V& v) {
    v.Enum("model", model, kGripperModelNames);
    v("hand", hand);
  }
  void Validate(std::string_view prefix) const;
};

/// An axis-aligned box in the hand frame [m]. Membership is by open intervals (GPD's strict tests).
struct HandBox {
  float lo[3] = {0, 0, 0};
  float hi[3] = {0, 0, 0};
  bool ContainsOpen(float x, float y, float z) const {
    return x > lo[0] && x < hi[0] && y > lo[1] && y < hi[1] && z > lo[2] && z < hi[2];
  }
};

/// Finger placement j of n along the binormal: the y offset o_j of the right finger's inner face
/// (GPD: Eigen LinSpaced(n, 0, s), the last one exactly s).
double FingerPlacementOffset(const HandGeometry& hand, int j, int n);

/// The hand volumes for placement offset o (FingerPlacementOffset) with fingertips at x = top.
/// `reach_m` bounds the palm's half space (x < bottom, any y) for the point test: GPD rejects a
/// hand when ANY neighbour in the hand slab lies behind the palm, within its query ball of radius
/// reach_m; the palm box is that half space clipped to the ball's bounding box.
struct HandVolumes {
  HandBox left_finger;   ///< x < top (lower x is the palm's anyway), y in (o - s, o - s + fw), |z| < h
  HandBox right_finger;  ///< x < top, y in (o, o + fw), |z| < h
  HandBox palm;          ///< x < bottom (half space within the query ball), z in (-h, h)
  HandBox closing;       ///< closing region: x in (bottom, top), y in (o - s + fw, o), z in (-h, h)
  HandBox palm_body;     ///< physical palm: x in [bottom - palm_thickness, bottom], y over the fingers
};
HandVolumes MakeHandVolumes(const HandGeometry& hand, double offset_m, double top_m, double reach_m);

}  // namespace tongs
