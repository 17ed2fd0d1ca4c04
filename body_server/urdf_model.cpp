#include "body_server/urdf_model.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include <console_bridge/console.h>
#include <tinyxml2.h>
#include <urdf_parser/urdf_parser.h>

namespace vorloop::body {
namespace {

using tinyxml2::XMLElement;

// Pre-check of the XML (phase 0). urdfdom reports errors only through console_bridge and returns
// nullptr, so every error a user can make is caught here first, with the line number.
class UrdfChecker {
 public:
  explicit UrdfChecker(std::string source) : source_(std::move(source)) {}

  void Check(std::string_view xml) {
    tinyxml2::XMLDocument doc;
    if (doc.Parse(xml.data(), xml.size()) != tinyxml2::XML_SUCCESS) {
      Fail(doc.ErrorLineNum(), std::string("malformed XML: ") + doc.ErrorStr());
    }
    const XMLElement* robot = doc.RootElement();
    if (robot == nullptr || std::string_view(robot->Name()) != "robot") {
      Fail(robot ? robot->GetLineNum() : 1, "the root element must be <robot>");
    }
    RequireAttribute(robot, "name", "robot");
    for (const XMLElement* e = robot->FirstChildElement("link"); e;
         e = e->NextSiblingElement("link")) {
      CheckLink(e);
    }
    if (links_.empty()) Fail(robot->GetLineNum(), "<robot> has no <link>");
    for (const XMLElement* e = robot->FirstChildElement("joint"); e;
         e = e->NextSiblingElement("joint")) {
      CheckJoint(e);
    }
    CheckTree(robot->GetLineNum());
    robot_line_ = robot->GetLineNum();
  }

  // The line of a link or joint that urdfdom reports. urdfdom and this checker parse the text
  // separately; where they disagree (malformed XML that one of them repairs, found by
  // tests/fuzz), the <robot> line stands in instead of failing.
  int LinkLine(const std::string& name) const {
    const auto it = links_.find(name);
    return it == links_.end() ? robot_line_ : it->second;
  }
  int JointLine(const std::string& name) const {
    const auto it = joint_lines_.find(name);
    return it == joint_lines_.end() ? robot_line_ : it->second;
  }

 private:
  [[noreturn]] void Fail(int line, const std::string& message) const {
    throw UrdfError(source_ + ":" + std::to_string(line) + ": " + message);
  }

  std::string RequireAttribute(const XMLElement* e, const char* attribute,
                               const std::string& what) const {
    const char* v = e->Attribute(attribute);
    if (v == nullptr || *v == '\0') {
      Fail(e->GetLineNum(),
           what + ": <" + e->Name() + "> needs a non-empty '" + attribute + "' attribute");
    }
    return v;
  }

  // Checks that attribute `attribute` of `e` (if present) holds exactly `count` finite numbers.
  void CheckNumbers(const XMLElement* e, const char* attribute, int count,
                    const std::string& what) const {
    const char* v = e->Attribute(attribute);
    if (v == nullptr) return;
    std::istringstream in(v);
    int n = 0;
    std::string token;
    while (in >> token) {
      char* end = nullptr;
      const double x = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || !std::isfinite(x)) {
        Fail(e->GetLineNum(), what + ": <" + e->Name() + " " + attribute + "=\"" + v + "\">: '" +
                                  token + "' is not a finite number");
      }
      ++n;
    }
    if (n != count) {
      Fail(e->GetLineNum(), what + ": <" + e->Name() + " " + attribute + "=\"" + v + "\"> has " +
                                std::to_string(n) + " numbers, expected " + std::to_string(count));
    }
  }

  void CheckOrigin(const XMLElement* parent, const std::string& what) const {
    if (const XMLElement* o = parent->FirstChildElement("origin")) {
      CheckNumbers(o, "xyz", 3, what);
      CheckNumbers(o, "rpy", 3, what);
    }
  }

  void CheckGeometry(const XMLElement* holder, const std::string& what) const {
    CheckOrigin(holder, what);
    const XMLElement* g = holder->FirstChildElement("geometry");
    if (g == nullptr)
      Fail(holder->GetLineNum(), what + ": <" + holder->Name() + "> needs <geometry>");
    const XMLElement* shape = g->FirstChildElement();
    if (shape == nullptr) Fail(g->GetLineNum(), what + ": <geometry> is empty");
    const std::string_view kind = shape->Name();
    if (kind == "sphere") {
      RequireAttribute(shape, "radius", what);
      CheckNumbers(shape, "radius", 1, what);
    } else if (kind == "box") {
      RequireAttribute(shape, "size", what);
      CheckNumbers(shape, "size", 3, what);
    } else if (kind == "cylinder") {
      RequireAttribute(shape, "radius", what);
      RequireAttribute(shape, "length", what);
      CheckNumbers(shape, "radius", 1, what);
      CheckNumbers(shape, "length", 1, what);
    } else if (kind == "mesh") {
      RequireAttribute(shape, "filename", what);
      CheckNumbers(shape, "scale", 3, what);
    } else {
      Fail(shape->GetLineNum(), what + ": unknown geometry <" + std::string(kind) +
                                    "> (expected sphere, box, cylinder or mesh)");
    }
  }

  void CheckLink(const XMLElement* e) {
    const std::string name = RequireAttribute(e, "name", "link");
    const std::string what = "link '" + name + "'";
    if (!links_.emplace(name, e->GetLineNum()).second) {
      Fail(e->GetLineNum(),
           what + " is defined twice (first at line " + std::to_string(links_.at(name)) + ")");
    }
    if (const XMLElement* in = e->FirstChildElement("inertial")) {
      CheckOrigin(in, what);
      const XMLElement* mass = in->FirstChildElement("mass");
      if (mass == nullptr) Fail(in->GetLineNum(), what + ": <inertial> needs <mass value=...>");
      RequireAttribute(mass, "value", what);
      CheckNumbers(mass, "value", 1, what);
      if (mass->DoubleAttribute("value") < 0.0) {
        Fail(mass->GetLineNum(), what + ": mass " + mass->Attribute("value") + " must be >= 0");
      }
      const XMLElement* inertia = in->FirstChildElement("inertia");
      if (inertia == nullptr) Fail(in->GetLineNum(), what + ": <inertial> needs <inertia>");
      for (const char* key : {"ixx", "iyy", "izz", "ixy", "ixz", "iyz"}) {
        RequireAttribute(inertia, key, what);
        CheckNumbers(inertia, key, 1, what);
      }
    }
    for (const char* tag : {"visual", "collision"}) {
      for (const XMLElement* v = e->FirstChildElement(tag); v; v = v->NextSiblingElement(tag)) {
        CheckGeometry(v, what);
      }
    }
  }

  void CheckJoint(const XMLElement* e) {
    const std::string name = RequireAttribute(e, "name", "joint");
    const std::string what = "joint '" + name + "'";
    if (!joint_lines_.emplace(name, e->GetLineNum()).second) {
      Fail(e->GetLineNum(), what + " is defined twice (first at line " +
                                std::to_string(joint_lines_.at(name)) + ")");
    }
    const std::string type = RequireAttribute(e, "type", what);
    if (type != "revolute" && type != "continuous" && type != "prismatic" && type != "fixed") {
      Fail(e->GetLineNum(), what + ": unsupported joint type '" + type +
                                "' (supported: revolute, continuous, prismatic, fixed)");
    }
    std::string ends[2];
    const char* tags[2] = {"parent", "child"};
    for (int i = 0; i < 2; ++i) {
      const XMLElement* x = e->FirstChildElement(tags[i]);
      if (x == nullptr) Fail(e->GetLineNum(), what + ": missing <" + tags[i] + " link=...>");
      ends[i] = RequireAttribute(x, "link", what);
      if (!links_.contains(ends[i])) {
        Fail(x->GetLineNum(), what + ": " + tags[i] + " link '" + ends[i] +
                                  "' is not a link of the model (links: " + LinkNames() + ")");
      }
    }
    if (ends[0] == ends[1])
      Fail(e->GetLineNum(), what + ": parent and child are both '" + ends[0] + "'");
    if (const auto [it, inserted] = parent_of_.emplace(ends[1], name); !inserted) {
      Fail(e->GetLineNum(), what + ": link '" + ends[1] + "' already has the parent joint '" +
                                it->second + "' (a link may have only one parent)");
    }
    edges_.emplace(ends[1], ends[0]);
    CheckOrigin(e, what);
    if (const XMLElement* axis = e->FirstChildElement("axis")) {
      RequireAttribute(axis, "xyz", what);
      CheckNumbers(axis, "xyz", 3, what);
      double x = 0, y = 0, z = 0;
      std::istringstream(axis->Attribute("xyz")) >> x >> y >> z;
      if (x * x + y * y + z * z < 1e-12) {
        Fail(axis->GetLineNum(),
             what + ": axis xyz=\"" + axis->Attribute("xyz") + "\" has zero length");
      }
    }
    const XMLElement* limit = e->FirstChildElement("limit");
    if ((type == "revolute" || type == "prismatic") && limit == nullptr) {
      Fail(e->GetLineNum(),
           what + ": a " + type + " joint needs <limit lower upper effort velocity>");
    }
    if (limit != nullptr) {
      for (const char* key : {"lower", "upper", "effort", "velocity"})
        CheckNumbers(limit, key, 1, what);
      if (limit->DoubleAttribute("lower") > limit->DoubleAttribute("upper")) {
        Fail(limit->GetLineNum(), what + ": limit lower=" + limit->Attribute("lower") +
                                      " is above upper=" + limit->Attribute("upper"));
      }
    }
    if (const XMLElement* d = e->FirstChildElement("dynamics")) {
      CheckNumbers(d, "damping", 1, what);
      CheckNumbers(d, "friction", 1, what);
      if (d->DoubleAttribute("damping") < 0.0) {
        Fail(d->GetLineNum(), what + ": damping " + d->Attribute("damping") + " must be >= 0");
      }
    }
  }

  // Each link has at most one parent (checked above); the model is a tree iff exactly one link
  // has no parent and walking up from every link reaches it without revisiting a link.
  void CheckTree(int robot_line) const {
    std::vector<std::string> roots;
    for (const auto& [link, line] : links_) {
      if (!edges_.contains(link)) roots.push_back(link);
    }
    for (const auto& [link, line] : links_) {
      std::string at = link;
      for (size_t hops = 0; edges_.contains(at); ++hops) {
        if (hops > links_.size()) {
          Fail(joint_lines_.at(parent_of_.at(link)), "the joints form a cycle through link '" +
                                                         link + "' (joint '" + parent_of_.at(link) +
                                                         "'); a URDF must be a tree");
        }
        at = edges_.at(at);
      }
    }
    if (roots.size() != 1) {
      std::string names;
      for (const auto& r : roots) names += (names.empty() ? "" : ", ") + r;
      Fail(robot_line,
           "the model must have exactly one root link (a link without parent "
           "joint); found " +
               std::to_string(roots.size()) + ": " + names);
    }
  }

  std::string LinkNames() const {
    std::string names;
    for (const auto& [link, line] : links_) names += (names.empty() ? "" : ", ") + link;
    return names;
  }

  std::string source_;
  std::map<std::string, int> links_;        // name -> line
  std::map<std::string, int> joint_lines_;  // name -> line
  int robot_line_{0};
  std::map<std::string, std::string> edges_;      // child link -> parent link
  std::map<std::string, std::string> parent_of_;  // child link -> joint name
};

UrdfPose ToPose(const urdf::Pose& pose) {
  UrdfPose out;
  out.p_m = {pose.position.x, pose.position.y, pose.position.z};
  double x = 0, y = 0, z = 0, w = 1;
  pose.rotation.getQuaternion(x, y, z, w);
  out.quat_wxyz = {w, x, y, z};
  return out;
}

UrdfVisual ToVisual(const urdf::Visual& v) {
  UrdfVisual out;
  out.X_LV = ToPose(v.origin);
  switch (v.geometry->type) {
    case urdf::Geometry::SPHERE: {
      out.shape = UrdfShape::kSphere;
      out.size_m = {static_cast<const urdf::Sphere&>(*v.geometry).radius, 0.0, 0.0};
      break;
    }
    case urdf::Geometry::BOX: {
      const auto& d = static_cast<const urdf::Box&>(*v.geometry).dim;
      out.shape = UrdfShape::kBox;
      out.size_m = {d.x, d.y, d.z};
      break;
    }
    case urdf::Geometry::CYLINDER: {
      const auto& c = static_cast<const urdf::Cylinder&>(*v.geometry);
      out.shape = UrdfShape::kCylinder;
      out.size_m = {c.radius, c.length, 0.0};
      break;
    }
    case urdf::Geometry::MESH: {
      const auto& m = static_cast<const urdf::Mesh&>(*v.geometry);
      out.shape = UrdfShape::kMesh;
      out.mesh_file = m.filename;
      out.size_m = {m.scale.x, m.scale.y, m.scale.z};
      break;
    }
  }
  if (v.material) {
    out.rgba = {v.material->color.r, v.material->color.g, v.material->color.b, v.material->color.a};
  }
  return out;
}

UrdfModel Parse(std::string_view xml, std::string source) {
  UrdfChecker checker(source);
  checker.Check(xml);

  console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_NONE);  // errors are ours
  const urdf::ModelInterfaceSharedPtr m = urdf::parseURDF(std::string(xml));
  if (!m) {
    throw UrdfError(source +
                    ": urdfdom rejected the file although it passed the structural "
                    "checks (unsupported URDF feature?)");
  }
  UrdfModel out;
  out.name = m->getName();
  out.source = source;
  // Links in file order is not kept by urdfdom (a map); use name order, which is deterministic.
  for (const auto& [name, link] : m->links_) {
    UrdfLink l;
    l.name = name;
    l.line = checker.LinkLine(name);
    if (link->inertial) {
      const urdf::Inertial& in = *link->inertial;
      l.mass_kg = in.mass;
      l.X_LI = ToPose(in.origin);
      l.inertia_kg_m2 = {in.ixx, in.iyy, in.izz, in.ixy, in.ixz, in.iyz};
    }
    for (const auto& v : link->visual_array) {
      if (v && v->geometry) l.visuals.push_back(ToVisual(*v));
    }
    out.links.push_back(std::move(l));
  }
  for (const auto& [name, joint] : m->joints_) {
    UrdfJoint j;
    j.name = name;
    j.line = checker.JointLine(name);
    switch (joint->type) {
      case urdf::Joint::REVOLUTE:
        j.type = UrdfJointType::kRevolute;
        break;
      case urdf::Joint::CONTINUOUS:
        j.type = UrdfJointType::kContinuous;
        break;
      case urdf::Joint::PRISMATIC:
        j.type = UrdfJointType::kPrismatic;
        break;
      case urdf::Joint::FIXED:
        j.type = UrdfJointType::kFixed;
        break;
      default:
        throw UrdfError(source + ":" + std::to_string(j.line) + ": joint '" + name +
                        "': unsupported joint type");
    }
    j.parent = joint->parent_link_name;
    j.child = joint->child_link_name;
    j.X_PJ = ToPose(joint->parent_to_joint_origin_transform);
    const double n = std::sqrt(joint->axis.x * joint->axis.x + joint->axis.y * joint->axis.y +
                               joint->axis.z * joint->axis.z);
    j.axis_J = {joint->axis.x / n, joint->axis.y / n, joint->axis.z / n};
    if (joint->limits &&
        (j.type == UrdfJointType::kRevolute || j.type == UrdfJointType::kPrismatic)) {
      j.has_limits = true;
      j.lower = joint->limits->lower;
      j.upper = joint->limits->upper;
    }
    if (joint->limits) {
      j.effort_limit = joint->limits->effort;
      j.velocity_limit = joint->limits->velocity;
    }
    if (joint->dynamics) {
      j.damping = joint->dynamics->damping;
      j.friction = joint->dynamics->friction;
    }
    out.joints.push_back(std::move(j));
  }
  std::sort(out.joints.begin(), out.joints.end(),
            [](const UrdfJoint& a, const UrdfJoint& b) { return a.line < b.line; });
  std::sort(out.links.begin(), out.links.end(),
            [](const UrdfLink& a, const UrdfLink& b) { return a.line < b.line; });
  out.root_link = out.FindLink(m->getRoot()->name);
  return out;
}

}  // namespace

std::string_view ToString(UrdfJointType type) {
  switch (type) {
    case UrdfJointType::kRevolute:
      return "revolute";
    case UrdfJointType::kContinuous:
      return "continuous";
    case UrdfJointType::kPrismatic:
      return "prismatic";
    case UrdfJointType::kFixed:
      return "fixed";
  }
  return "?";
}

int UrdfModel::FindJoint(std::string_view name) const {
  for (size_t i = 0; i < joints.size(); ++i) {
    if (joints[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

int UrdfModel::FindLink(std::string_view name) const {
  for (size_t i = 0; i < links.size(); ++i) {
    if (links[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

std::string UrdfModel::JointNames() const {
  std::string names;
  for (const auto& j : joints) names += (names.empty() ? "" : ", ") + j.name;
  return names;
}

UrdfModel ParseUrdfFile(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw UrdfError(file.string() + ": cannot open URDF file");
  std::ostringstream text;
  text << in.rdbuf();
  return Parse(text.str(), file.string());
}

UrdfModel ParseUrdfString(std::string_view xml, std::string source_name) {
  return Parse(xml, std::move(source_name));
}

}  // namespace vorloop::body
