// MuJoCo 2.2.2 world for settling scenes (and, later, grasp trials): the table as a plane at z = 0,
// optional box walls (a mocap body that can be lifted away), and one free body per object whose
// collision shape is MuJoCo's convex hull of the object's mesh (mesh geoms collide as hulls).
//
// Meshes travel to MuJoCo through its virtual file system as binary STL (no files on disk).
// Poses are read back from the mesh geom's frame: MuJoCo recentres a mesh at its centre of mass,
// so each object keeps the constant T_geom_object measured when the world is built.
// MuJoCo types stay in physics.cc.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string_view>
#include <vector>

#include "geometry/types.h"
#include "sim/scene.h"

namespace tongs {

struct PhysicsConfig {
  double timestep_s = 0.002;        ///< integrator step [s] (MuJoCo default; stable for 3-20 cm objects)
  double friction = 0.8;            ///< sliding friction coefficient (household objects on wood/plastic)
  double torsional_friction = 0.005;///< torsional friction [m] (MuJoCo default)
  double rolling_friction = 0.001;  ///< rolling friction [m] (fruit and balls stop within ~1 s, not roll on)
  double density_kg_m3 = 1000.0;    ///< object density [kg/m^3] (masses from hull volume)
  double rest_speed_m_s = 0.005;    ///< an object is at rest below this linear speed [m/s]
  double rest_angular_rad_s = 0.05; ///< ... and below this angular speed [rad/s]
  double max_settle_s = 3.0;        ///< settling gives up after this simulated time [s]

  template <class V>
  void VisitFields(V& v) {
    v("timestep_s", timestep_s); v("friction", friction); v("torsional_friction", torsional_friction);
    v("rolling_friction", rolling_friction); v("density_kg_m3", density_kg_m3);
    v("rest_speed_m_s", rest_speed_m_s); v("rest_angular_rad_s", rest_angular_rad_s);
    v("max_settle_s", max_settle_s);
  }
  void Validate(std::string_view prefix) const;
};

/// Four walls standing on the table around [min_x, max_x] x [min_y, max_y] (inner faces).
struct BoxWalls {
  double min_x_m = 0.0, min_y_m = 0.0, max_x_m = 0.3, max_y_m = 0.3;  ///< inner extent [m]
  double height_m = 0.12;     ///< wall height above the table [m]
  double thickness_m = 0.01;  ///< wall thickness [m]
};

/// mj_loadXML keeps global parser state in MuJoCo 2.2.2 (mj_freeLastXML): every model load in the
/// process (PhysicsWorld, sim/trial.cc) holds this one mutex.
std::mutex& MujocoLoadMutex();

class PhysicsWorld {
 public:
  /// Builds the model. Every object starts at its T_base_object; `box` adds the walls.
  /// Throws tongs::Error(kRuntime) with MuJoCo's message if the model does not compile.
  PhysicsWorld(const std::vector<SceneObject>& objects, const PhysicsConfig& config,
               const std::optional<BoxWalls>& box = std::nullopt);
  ~PhysicsWorld();
  PhysicsWorld(const PhysicsWorld&) = delete;
  PhysicsWorld& operator=(const PhysicsWorld&) = delete;

  std::size_t num_objects() const noexcept;
  double time_s() const noexcept;

  /// Teleports object i (zero velocity).
  void SetPose(std::size_t i, const Isometry3& T_base_object);
  Isometry3 Pose(std::size_t i) const;
  /// A held object is frozen in place: after every step its pose is restored and its velocity
  /// zeroed (used to park objects that have not been dropped yet, far from everything).
  void SetHeld(std::size_t i, bool held);
  bool held(std::size_t i) const;

  /// Moves the box walls out of the scene in one step (VGN removes the box body).
  void RemoveBox();

  void Step(int steps = 1);
  /// True when every free (not held) object is below the rest speeds.
  bool AtRest() const;
  /// Steps until AtRest() (checked every 10 steps, after at least min_s) or max_s elapses;
  /// returns the simulated time spent [s].
  double Settle(double max_s, double min_s = 0.05);

  /// True if object i's hull touches or penetrates another object's (not the table, not the box)
  /// at the current poses (MuJoCo collision detection, no stepping).
  bool TouchesOtherObject(std::size_t i, double margin_m = 0.0);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tongs
