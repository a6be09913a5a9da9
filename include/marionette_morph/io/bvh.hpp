// BVH motion capture (Biovision hierarchy): a joint tree with offsets and Euler /
// translation channels in any order, then frames of channel values.
//
// Conventions (those of the format): lengths in the file's own unit; angles in the
// file in degrees, returned in radians; a joint's local transform is
// translate(offset [+ position channels]) * R(c1) * R(c2) * R(c3) for its rotation
// channels c1, c2, c3 in the order listed (so "Zrotation Yrotation Xrotation" is
// R = Rz Ry Rx). World frame: the file's (CMU: y up).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "marionette_morph/core/types.hpp"
#include "marionette_morph/io/input_limits.hpp"

namespace marionette_morph {

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

struct BvhJoint {
  std::string name;             ///< "End Site" ends are named "<parent>_end"
  int parent = -1;              ///< index into joints, -1 for the root
  Vector3 offset = Vector3::Zero();
  std::vector<BvhChannel> channels;
  int first_channel = 0;        ///< column of its first channel in a frame
  bool end_site = false;
};

struct BvhMotion {
  std::string origin;               ///< file name, for messages
  std::vector<BvhJoint> joints;     ///< parents before children
  double frame_time = 0.0;          ///< s
  Matrix frames;                    ///< frames x channels, angles converted to rad
  int numFrames() const { return static_cast<int>(frames.rows()); }
  int numChannels() const { return static_cast<int>(frames.cols()); }
  int jointIndex(const std::string& name) const;  ///< -1 if absent

  /// The joint's rotation relative to its parent at frame k (its channels composed).
  Matrix3 localRotation(int joint, int frame) const;
  /// The joint's translation channels at frame k (zero if it has none).
  Vector3 localTranslation(int joint, int frame) const;
  /// World positions of every joint (and end site) at frame k.
  std::vector<Vector3> worldPositions(int frame) const;
  /// World orientations of every joint at frame k.
  std::vector<Matrix3> worldRotations(int frame) const;
};

/// A pose that a recording starts with and leaves in one frame, as the calibration
/// T-pose that CMU's BVH conversion puts in frame 0 (the actor's motion proper starts
/// at frame 1, far from it). Detected when the leading frames hold one pose (every
/// joint within 0.1 degree of the first frame) and the next frame turns some joint by
/// at least kLeadingPoseMinJump and by at least kLeadingPoseJumpRatio times the
/// largest turn of any joint between consecutive frames over the following second:
/// a jump that no motion in the recording comes near.
struct LeadingPose {
  int frames = 0;            ///< frames that hold the pose (0: no leading pose)
  double jump = 0.0;         ///< rad: the largest joint turn from the pose to the next frame
  std::string joint;         ///< the joint that turns by `jump`
  double motion_turn = 0.0;  ///< rad: the largest turn between frames over the second after
};
inline constexpr double kLeadingPoseMinJump = 20.0 * M_PI / 180.0;
inline constexpr double kLeadingPoseJumpRatio = 8.0;
LeadingPose detectLeadingPose(const BvhMotion& motion);

/// Reads a BVH file. Throws MorphError naming file, line and the token at fault
/// (e.g. "walk.bvh:12: expected '{' after JOINT LeftLeg, found 'OFFSET'").
/// A file beyond `limits` (size, frames, channels, nesting) is refused, naming the limit.
BvhMotion readBvh(const std::string& path, const InputLimits& limits = InputLimits());
/// The same from text; `origin` names it in messages.
BvhMotion parseBvh(const std::string& text, const std::string& origin, const InputLimits& limits = InputLimits());

}  // namespace marionette_morph
