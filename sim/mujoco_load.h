// Internal to sim/: the one way a MuJoCo model is compiled in tongs (PhysicsWorld, trials).
// MuJoCo types stay in sim/*.cc and this header; nothing public includes it.
#pragma once

#include <mujoco/mujoco.h>

#include <string>
#include <utility>
#include <vector>

namespace tongs::sim_internal {

/// Compiles MJCF text with in-memory files (name, bytes) through MuJoCo's virtual file system,
/// under MujocoLoadMutex() and with MuJoCo's warning log silenced (warnings are read from
/// mjData::warning). Throws tongs::Error(kRuntime) with MuJoCo's message, naming `what`.
mjModel* LoadMjcf(const std::string& xml, const std::vector<std::pair<std::string, std::string>>& files,
                  const char* what);

}  // namespace tongs::sim_internal
