// URDF in plain structs: phase 1 of loading a body (the two-phase load of Simbody's URDFReader:
// parse into plain URDF structs with file:line diagnostics, no Simbody; body_plant.cpp then builds
// the plant).
//
// ParseUrdfFile() checks the XML itself first (tinyxml2, with line numbers: missing or duplicate
// names, unknown joint types, unknown parent/child links, bad numbers, several parents, cycles,
// no root), then lets urdfdom build its model and copies it into the structs below. Nothing here
// depends on Simbody. Supported joint types: revolute, continuous, prismatic, fixed.
//
// Units: m, rad, kg, kg·m², N·m (N for prismatic), N·m·s/rad. Frames follow URDF: the joint frame J
// is placed in the parent link frame P by `X_PJ` and coincides with the child link frame.
#pragma once

#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vorloop::body {

/// Thrown for every invalid URDF; what() names the file, line, element and offending value.
class UrdfError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

using Vec3d = std::array<double, 3>;

/// A rigid transform: translation and unit quaternion (w, x, y, z), URDF <origin xyz rpy>.
struct UrdfPose {
  Vec3d p_m{0.0, 0.0, 0.0};
  std::array<double, 4> quat_wxyz{1.0, 0.0, 0.0, 0.0};
};

enum class UrdfJointType { kRevolute, kContinuous, kPrismatic, kFixed };
std::string_view ToString(UrdfJointType type);

enum class UrdfShape { kSphere, kBox, kCylinder, kMesh };

/// One <visual> element (drawing only; it has no effect on the dynamics).
struct UrdfVisual {
  UrdfShape shape{UrdfShape::kSphere};
  UrdfPose X_LV;                ///< visual frame in the link frame
  Vec3d size_m{0.0, 0.0, 0.0};  ///< sphere: {r,-,-}; box: {x,y,z}; cylinder: {r,length,-}
  std::string mesh_file;        ///< mesh only
  std::array<double, 4> rgba{0.7, 0.7, 0.7, 1.0};
};

struct UrdfLink {
  std::string name;
  int line{0};  ///< line of <link> in the file (for later messages)
  double mass_kg{0.0};
  UrdfPose X_LI;  ///< inertial frame (origin = centre of mass) in the link frame
  /// Inertia about the centre of mass, in the inertial frame: ixx, iyy, izz, ixy, ixz, iyz.
  std::array<double, 6> inertia_kg_m2{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::vector<UrdfVisual> visuals;
};

struct UrdfJoint {
  std::string name;
  int line{0};
  UrdfJointType type{UrdfJointType::kFixed};
  std::string parent, child;      ///< link names
  UrdfPose X_PJ;                  ///< joint frame in the parent link frame
  Vec3d axis_J{1.0, 0.0, 0.0};    ///< unit axis in the joint frame
  bool has_limits{false};         ///< revolute/prismatic: true; continuous/fixed: false
  double lower{0.0}, upper{0.0};  ///< rad or m
  double effort_limit{0.0};       ///< N·m or N (0 = none given)
  double velocity_limit{0.0};     ///< rad/s or m/s
  double damping{0.0};            ///< viscous, N·m·s/rad (N·s/m)
  double friction{0.0};           ///< read but not simulated (see docs/body.md)
};

struct UrdfModel {
  std::string name;
  std::string source;  ///< file name (or source name), for messages
  std::vector<UrdfLink> links;
  std::vector<UrdfJoint> joints;  ///< in file order
  int root_link{0};               ///< index into links of the link with no parent joint

  /// Index of the joint/link named `name`, or -1.
  int FindJoint(std::string_view name) const;
  int FindLink(std::string_view name) const;
  /// "a, b, c": the names, for "known: ..." in messages.
  std::string JointNames() const;
};

/// Parses and checks a URDF file. Throws UrdfError ("file:line: joint 'j': ...") on any problem.
UrdfModel ParseUrdfFile(const std::filesystem::path& file);
/// Same for a string; `source_name` stands in for the file name in messages.
UrdfModel ParseUrdfString(std::string_view xml, std::string source_name);

}  // namespace vorloop::body
