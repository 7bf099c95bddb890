// grasps.json (schema tongs.grasps/1, written by `tongs detect --grasp-json`, read by `tongs pick
// --grasp-json`): a list of grasps, ranked best first, either at the top level or under
// "grasps". Each grasp is given by "T_base_grasp" (4x4, row-major) or by "position_m" +
// "approach" / "binormal" / "axis" (each [x, y, z]); "width_m" and "score" are optional numbers.
// The parser lives here rather than in tools/ so the fuzz target (fuzz/check_files.cc) runs the
// same code as the CLI.
#pragma once

#include <string>
#include <vector>

#include "robot/pick.h"

namespace tongs::robot {

/// Parses grasps.json text. camera_frame: the grasps are in the camera frame and are mapped
/// with config.T_base_camera (GraspFromCamera). Throws tongs::Error(kInvalidInput) naming
/// `source` and the problem (not JSON, wrong shape or type, not a rigid transform, no grasps).
std::vector<GraspToExecute> ParseGraspsJson(const std::string& text, const std::string& source, bool camera_frame,
                                            const PickConfig& config);

}  // namespace tongs::robot
