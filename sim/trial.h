// One physical grasp trial (issue 6 item 3): the chosen grasp executed by the configured gripper as
// a floating hand in a simulated scene.
//
//   1. Collision, on the FULL meshes (not only what the camera saw): the hand's boxes (two fingers
//      open to the maximal aperture, the palm plate behind them) at the pre-grasp pose (backed off
//      pregrasp_offset_m along the approach) and at the grasp pose must not intersect any object
//      mesh or the table slab deeper than collision_tolerance_m. Exact box/triangle-mesh intersection through Embree: the box edges
//      are cast as rays against the meshes, the mesh edges inside the box's bounds are tested
//      against the box, and an object wholly inside a box is caught by its vertices.
//   2. Physics (MuJoCo, sim/physics.h): objects as convex hulls at their scene poses; the hand is a
//      mocap-driven palm with two fingers on slide joints, each pushed by a constant closing force
//      (grip_force_n). The fingers close, the hand lifts lift_height_m along +z of the base frame,
//      then shakes (a sinusoid along the hand axis). Success if an object is still between the
//      fingers, touching both, and has risen with the hand; the objects held are recorded.
//   3. GPD's analytic label (friction cone, SPEC (f)) is computed beside the physical outcome, from
//      a dense sampling of the full surfaces with their true normals (sim/datagen.h LabelHand).
//
// TrialStyle::kVgn follows VGN/GIGA's execution instead (eval-protocols.md §1.1): fail at once if
// the hand collides at the pre-grasp pose; move to the grasp in 2 mm steps, stopping at the first
// contact (contact does not fail the grasp); close; retreat (a side grasp, approach more than 60 deg
// from -z, lifts 10 cm along +z, otherwise backs off 10 cm along the approach); success if the
// fingers still touch a body and the opening is above 10% of the maximal aperture.
//
// Hand frame = the Planner's Grasp frame (engine/types.h): x approach, y closing direction, z hand
// axis, origin at the palm centre; fingers span x in [0, finger_length], the inner faces at
// y = +-max_aperture/2, the palm plate x in [-palm_thickness, 0]. Deterministic: no random draws.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/config_fields.h"
#include "geometry/gripper.h"
#include "geometry/types.h"
#include "kernels/antipodal.h"
#include "sim/physics.h"
#include "sim/scene.h"

namespace tongs {

enum class TrialStyle { kTongs, kVgn };
inline constexpr EnumEntry<TrialStyle> kTrialStyleNames[] = {{"tongs", TrialStyle::kTongs},
                                                             {"vgn", TrialStyle::kVgn}};

struct TrialConfig {
  TrialStyle style = TrialStyle::kTongs;  ///< execution and success test (see header)
  double pregrasp_offset_m = 0.05;    ///< pre-grasp pose backed off along the approach [m] (VGN 5 cm)
  double collision_tolerance_m = 0.002;  ///< box/mesh intersections shallower than this are not
                                         ///< collisions [m]: a finger brushing a surface within the
                                         ///< sensor's noise (~1.5 mm at 0.65 m) and the planner's
                                         ///< 3 mm voxels pushes the object in the physics instead
  double grip_force_n = 40.0;         ///< closing force per finger [N] (Robotiq 2F-85: 20-235 N)
  double finger_friction = 1.0;       ///< finger pad/object sliding friction [] (rubber pads)
  double close_time_s = 0.5;          ///< simulated time allowed for closing [s]
  double lift_height_m = 0.10;        ///< lift along +z of the base frame [m] (VGN 10 cm)
  double lift_speed_m_s = 0.10;       ///< hand speed while lifting and approaching [m/s] (VGN 0.1)
  double shake_amplitude_m = 0.02;    ///< shake sinusoid amplitude along the hand axis [m]; 0: no shake
  double shake_frequency_hz = 2.0;    ///< [Hz]
  double shake_time_s = 1.0;          ///< [s]
  double min_lift_m = 0.05;           ///< a held object must have risen at least this much [m]
  double vgn_min_width_fraction = 0.1;  ///< kVgn: success needs opening > this x max aperture []
  double label_spacing_m = 0.002;     ///< surface sampling for the analytic label [m]
  AntipodalConfig antipodal;          ///< friction cone for the analytic label (GPD's defaults)
  PhysicsConfig physics;              ///< integrator, object friction and density

  template <class V>
  void VisitFields(V& v) {
    v.Enum("style", style, kTrialStyleNames);
    v("pregrasp_offset_m", pregrasp_offset_m); v("collision_tolerance_m", collision_tolerance_m);
    v("grip_force_n", grip_force_n);
    v("finger_friction", finger_friction); v("close_time_s", close_time_s);
    v("lift_height_m", lift_height_m); v("lift_speed_m_s", lift_speed_m_s);
    v("shake_amplitude_m", shake_amplitude_m); v("shake_frequency_hz", shake_frequency_hz);
    v("shake_time_s", shake_time_s); v("min_lift_m", min_lift_m);
    v("vgn_min_width_fraction", vgn_min_width_fraction); v("label_spacing_m", label_spacing_m);
    v("antipodal", antipodal); v("physics", physics);
  }
  void Validate(std::string_view prefix) const;
};

/// The grasp to execute: the Planner's Grasp frame and finger length (engine/types.h).
struct TrialGrasp {
  Isometry3 T_base_hand = Isometry3::Identity();  ///< palm-centred hand frame in the base frame
  double finger_length_m = 0.06;                  ///< palm to fingertip along the approach [m]
};

enum class TrialOutcome : uint8_t {
  kSuccess,            ///< an object stayed in the hand
  kCollisionPregrasp,  ///< the hand at the pre-grasp pose intersects a mesh or the table
  kCollisionGrasp,     ///< the hand at the grasp pose intersects a mesh or the table (kTongs)
  kEmpty,              ///< the fingers closed on nothing
  kSlipped,            ///< something was grasped but did not stay in the hand through lift and shake
  kUnstable,           ///< the simulation diverged (counted as a failure)
};
inline constexpr EnumEntry<TrialOutcome> kTrialOutcomeNames[] = {
    {"success", TrialOutcome::kSuccess},   {"collision_pregrasp", TrialOutcome::kCollisionPregrasp},
    {"collision_grasp", TrialOutcome::kCollisionGrasp}, {"empty", TrialOutcome::kEmpty},
    {"slipped", TrialOutcome::kSlipped},   {"unstable", TrialOutcome::kUnstable}};

struct TrialResult {
  TrialOutcome outcome = TrialOutcome::kEmpty;
  bool success() const { return outcome == TrialOutcome::kSuccess; }
  std::vector<int> held;          ///< indices into Scene::objects held at the end (success: non-empty)
  int collided_with = -2;         ///< collision outcomes: object index, -1 = the table; else -2
  double final_width_m = 0;       ///< finger opening at the end [m]
  AntipodalLabel analytic = AntipodalLabel::kNone;  ///< GPD's label against the full surfaces
  bool analytic_collides = false; ///< the label's own point-based collision test
  int analytic_object = -1;       ///< object with most points in the closing region, -1 if none
  std::string reason;             ///< one line for people, e.g. "fingers closed on nothing"
  double sim_time_s = 0;          ///< simulated time [s]
  /// Object poses at the end of the trial (held objects in the hand; the rest as they settled).
  std::vector<Isometry3> T_base_objects_after;
};

/// Which hand boxes of `hand` at T_base_hand intersect the scene: object index, -1 for the table,
/// -2 for none (the first found in object order, table last). Intersections shallower than
/// tolerance_m (the boxes shrunk by it on every face) do not count.
int HandCollision(const Scene& scene, const HandGeometry& hand, const TrialGrasp& grasp, double tolerance_m = 0.0);

/// Runs one trial (see header). Throws tongs::Error(kInvalidInput) for a bad config or hand.
TrialResult RunTrial(const Scene& scene, const HandGeometry& hand, const TrialGrasp& grasp,
                     const TrialConfig& config);

}  // namespace tongs
