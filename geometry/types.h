// Scalar and geometric types used across tongs.
//
// Conventions (DESIGN.md "Contracts"): metres, radians, right-handed frames. A transform is named
// target-first for what it maps: T_base_camera maps camera coordinates into the base frame, so
// T_base_grasp = T_base_camera * T_camera_grasp reads (and checks) itself.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tongs {

using Scalar = double;                       ///< poses and small linear algebra
using Vec3 = Eigen::Matrix<Scalar, 3, 1>;
using Vec3f = Eigen::Vector3f;               ///< point data (clouds are float32)
using Mat3 = Eigen::Matrix<Scalar, 3, 3>;
using Mat3f = Eigen::Matrix3f;
using Quat = Eigen::Quaternion<Scalar>;
using Isometry3 = Eigen::Transform<Scalar, 3, Eigen::Isometry>;
using Isometry3f = Eigen::Transform<float, 3, Eigen::Isometry>;

}  // namespace tongs
