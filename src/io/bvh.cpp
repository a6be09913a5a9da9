#include "marionette_morph/io/bvh.hpp"

#include "byte_order_mark.hpp"
#include "marionette_morph/io/input_limits.hpp"

#include <algorithm>
#include <Eigen/Geometry>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace marionette_morph {

namespace {
constexpr double kDegree = M_PI / 180.0;

/// Whitespace-separated tokens with their line numbers.
class Tokenizer {
 public:
  Tokenizer(const std::string& text, std::string origin) : origin_(std::move(origin)) {
    int line = 1;
    std::string token;
    auto flush = [&] {
      if (!token.empty()) tokens_.push_back({token, line});
      token.clear();
    };
    for (size_t i = byteOrderMarkLength(text); i < text.size(); ++i) {
      const char c = text[i];
      if (c == '\n') { flush(); ++line; }
      else if (std::isspace(static_cast<unsigned char>(c))) flush();
      else if (c == '{' || c == '}') { flush(); tokens_.push_back({std::string(1, c), line}); }
      else token += c;
    }
    flush();
    last_line_ = line;
  }
  bool done() const { return pos_ >= tokens_.size(); }
  size_t remaining() const { return tokens_.size() - pos_; }
  int line() const { return done() ? last_line_ : tokens_[pos_].line; }
  const std::string& peek() const {
    static const std::string end = "<end of file>";
    return done() ? end : tokens_[pos_].text;
  }
  std::string next() {
    std::string t = peek();
    if (!done()) ++pos_;
    return t;
  }
  [[noreturn]] void fail(const std::string& what) const { failAt(line(), what); }
  [[noreturn]] void failAt(int line, const std::string& what) const {
    throw MorphError(origin_ + ":" + std::to_string(line) + ": " + what);
  }
  void expect(const std::string& wanted, const std::string& context) {
    if (peek() != wanted) fail("expected '" + wanted + "' " + context + ", found '" + peek() + "'");
    next();
  }
  double number(const std::string& what) {
    const std::string t = peek();
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(t.c_str(), &end);
    if (t.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v))
      fail("expected a number for " + what + ", found '" + t + "'");
    next();
    return v;
  }
  long integer(const std::string& what) {
    const std::string t = peek();
    char* end = nullptr;
    const long v = std::strtol(t.c_str(), &end, 10);
    if (t.empty() || *end != '\0') fail("expected an integer for " + what + ", found '" + t + "'");
    next();
    return v;
  }

 private:
  struct Token {
    std::string text;
    int line;
  };
  std::string origin_;
  std::vector<Token> tokens_;
  size_t pos_ = 0;
  int last_line_ = 1;
};

BvhChannel channelFromName(Tokenizer& tok) {
  static const std::pair<const char*, BvhChannel> names[] = {
      {"Xposition", BvhChannel::kXposition}, {"Yposition", BvhChannel::kYposition},
      {"Zposition", BvhChannel::kZposition}, {"Xrotation", BvhChannel::kXrotation},
      {"Yrotation", BvhChannel::kYrotation}, {"Zrotation", BvhChannel::kZrotation}};
  const std::string t = tok.peek();
  for (const auto& [name, channel] : names)
    if (t == name) {
      tok.next();
      return channel;
    }
  tok.fail("unknown channel '" + t + "' (expected X/Y/Z position or rotation)");
}

bool isRotation(BvhChannel c) { return c == BvhChannel::kXrotation || c == BvhChannel::kYrotation || c == BvhChannel::kZrotation; }

/// Parses "NAME { OFFSET x y z [CHANNELS n ...] (JOINT ...| End Site {...})* }".
void parseJoint(Tokenizer& tok, BvhMotion& motion, int parent, const std::string& name, int& channels,
                const InputLimits& limits, int depth) {
  if (depth > limits.max_depth)
    tok.fail("joint " + name + " is nested " + std::to_string(depth) + " deep, beyond the limit of " +
             std::to_string(limits.max_depth) + " (InputLimits::max_depth)");
  if (motion.jointIndex(name) >= 0) tok.fail("joint name '" + name + "' is used twice");
  BvhJoint joint;
  joint.name = name;
  joint.parent = parent;
  const int index = static_cast<int>(motion.joints.size());
  tok.expect("{", "after joint " + name);
  tok.expect("OFFSET", "in joint " + name);
  for (int a = 0; a < 3; ++a) joint.offset[a] = tok.number("the OFFSET of " + name);
  joint.first_channel = channels;
  if (tok.peek() == "CHANNELS") {
    tok.next();
    const long n = tok.integer("the CHANNELS count of " + name);
    if (n < 0 || n > 6) tok.fail("joint " + name + ": CHANNELS count " + std::to_string(n) + " is not 0 to 6");
    for (long i = 0; i < n; ++i) joint.channels.push_back(channelFromName(tok));
  }
  channels += static_cast<int>(joint.channels.size());
  if (channels > limits.max_channels)
    tok.fail("the hierarchy has more than " + std::to_string(limits.max_channels) +
             " channels, the limit (--max-channels of morph and morph_client, InputLimits::max_channels)");
  motion.joints.push_back(joint);
  bool children = false;
  while (tok.peek() != "}") {
    if (tok.done()) tok.fail("joint " + name + " is not closed with '}'");
    const std::string keyword = tok.next();
    if (keyword == "JOINT") {
      const std::string child = tok.next();
      if (child == "{" || child == "}") tok.fail("JOINT without a name in " + name);
      parseJoint(tok, motion, index, child, channels, limits, depth + 1);
      children = true;
    } else if (keyword == "End") {
      tok.expect("Site", "after 'End' in " + name);
      tok.expect("{", "after End Site of " + name);
      tok.expect("OFFSET", "in the End Site of " + name);
      BvhJoint end;
      end.name = name + "_end";
      end.parent = index;
      end.end_site = true;
      end.first_channel = channels;
      for (int a = 0; a < 3; ++a) end.offset[a] = tok.number("the End Site OFFSET of " + name);
      tok.expect("}", "closing the End Site of " + name);
      motion.joints.push_back(end);
      children = true;
    } else {
      tok.fail("unexpected '" + keyword + "' in joint " + name + " (expected JOINT, End Site or '}')");
    }
  }
  tok.next();  // '}'
  if (!children) tok.fail("joint " + name + " has neither child joints nor an End Site");
}
}  // namespace

int BvhMotion::jointIndex(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

Matrix3 BvhMotion::localRotation(int joint, int frame) const {
  const BvhJoint& j = joints[joint];
  Matrix3 r = Matrix3::Identity();
  for (size_t c = 0; c < j.channels.size(); ++c) {
    const double angle = frames(frame, j.first_channel + c);
    switch (j.channels[c]) {
      case BvhChannel::kXrotation: r = r * Eigen::AngleAxisd(angle, Vector3::UnitX()).toRotationMatrix(); break;
      case BvhChannel::kYrotation: r = r * Eigen::AngleAxisd(angle, Vector3::UnitY()).toRotationMatrix(); break;
      case BvhChannel::kZrotation: r = r * Eigen::AngleAxisd(angle, Vector3::UnitZ()).toRotationMatrix(); break;
      default: break;
    }
  }
  return r;
}

Vector3 BvhMotion::localTranslation(int joint, int frame) const {
  const BvhJoint& j = joints[joint];
  Vector3 t = Vector3::Zero();
  for (size_t c = 0; c < j.channels.size(); ++c) {
    const double v = frames(frame, j.first_channel + c);
    if (j.channels[c] == BvhChannel::kXposition) t.x() = v;
    if (j.channels[c] == BvhChannel::kYposition) t.y() = v;
    if (j.channels[c] == BvhChannel::kZposition) t.z() = v;
  }
  return t;
}

std::vector<Matrix3> BvhMotion::worldRotations(int frame) const {
  std::vector<Matrix3> r(joints.size());
  for (size_t i = 0; i < joints.size(); ++i) {
    const Matrix3 local = localRotation(static_cast<int>(i), frame);
    r[i] = joints[i].parent < 0 ? local : r[joints[i].parent] * local;
  }
  return r;
}

std::vector<Vector3> BvhMotion::worldPositions(int frame) const {
  const std::vector<Matrix3> r = worldRotations(frame);
  std::vector<Vector3> p(joints.size());
  for (size_t i = 0; i < joints.size(); ++i) {
    const Vector3 local = joints[i].offset + localTranslation(static_cast<int>(i), frame);
    p[i] = joints[i].parent < 0 ? local : Vector3(p[joints[i].parent] + r[joints[i].parent] * local);
  }
  return p;
}

namespace {
/// The largest rotation angle (rad) of any joint between frames a and b, and which joint.
double largestTurn(const BvhMotion& motion, int a, int b, int* joint = nullptr) {
  double largest = 0.0;
  for (size_t j = 0; j < motion.joints.size(); ++j) {
    if (motion.joints[j].channels.empty()) continue;
    const Matrix3 relative = motion.localRotation(static_cast<int>(j), a).transpose() *
                             motion.localRotation(static_cast<int>(j), b);
    const double angle = Eigen::AngleAxisd(relative).angle();
    if (angle > largest) {
      largest = angle;
      if (joint) *joint = static_cast<int>(j);
    }
  }
  return largest;
}
}  // namespace

LeadingPose detectLeadingPose(const BvhMotion& motion) {
  constexpr double kSamePose = 0.1 * kDegree;
  const int n = motion.numFrames();
  int held = 1;  // frames 0 .. held-1 hold frame 0's pose
  while (held < n && largestTurn(motion, 0, held) < kSamePose) ++held;
  if (held + 1 >= n) return {};  // the whole recording holds the pose, or one frame follows it
  LeadingPose pose;
  int joint = -1;
  pose.jump = largestTurn(motion, held - 1, held, &joint);
  const int second = std::max(1, static_cast<int>(std::lround(1.0 / motion.frame_time)));
  for (int k = held; k + 1 < n && k < held + second; ++k) pose.motion_turn = std::max(pose.motion_turn, largestTurn(motion, k, k + 1));
  if (pose.jump < kLeadingPoseMinJump || pose.jump < kLeadingPoseJumpRatio * pose.motion_turn) return {};
  pose.frames = held;
  pose.joint = motion.joints[joint].name;
  return pose;
}

BvhMotion parseBvh(const std::string& text, const std::string& origin, const InputLimits& limits) {
  Tokenizer tok(text, origin);
  BvhMotion motion;
  motion.origin = origin;
  tok.expect("HIERARCHY", "at the start of a BVH file");
  tok.expect("ROOT", "after HIERARCHY");
  const std::string root = tok.next();
  if (root == "{") tok.fail("ROOT without a name");
  int channels = 0;
  parseJoint(tok, motion, -1, root, channels, limits, 1);
  if (tok.peek() == "ROOT") tok.fail("a second ROOT: only one skeleton per file is supported");
  tok.expect("MOTION", "after the hierarchy");
  tok.expect("Frames:", "after MOTION");
  const int frames_line = tok.line();
  const long frames = tok.integer("Frames:");
  if (frames < 1) tok.failAt(frames_line, "Frames: " + std::to_string(frames) + " (needs at least one frame)");
  if (frames > limits.max_samples)
    tok.failAt(frames_line, "Frames: " + std::to_string(frames) + " is beyond the limit of " +
                                std::to_string(limits.max_samples) +
                                " (--max-samples of morph and morph_client, InputLimits::max_samples)");
  tok.expect("Frame", "after the frame count");
  tok.expect("Time:", "after 'Frame'");
  const int frame_time_line = tok.line();
  motion.frame_time = tok.number("Frame Time:");
  if (!(motion.frame_time > 0)) tok.failAt(frame_time_line, "Frame Time: must be > 0 s");
  // Rows for the frames the file can hold (a count larger than its values is a
  // truncated file, refused below at the first missing frame).
  const long room = channels > 0 ? static_cast<long>(tok.remaining() / channels) + 1 : frames;
  motion.frames.resize(std::min(frames, room), channels);
  int previous_line = tok.line() - 1;
  for (long k = 0; k < frames; ++k) {
    if (tok.done()) tok.fail("frame " + std::to_string(k) + " of " + std::to_string(frames) + " is missing");
    const int line = tok.line();
    if (line == previous_line) tok.fail("frame " + std::to_string(k - 1) + " has more than " + std::to_string(channels) + " values");
    for (int c = 0; c < channels; ++c) {
      if (tok.line() != line || tok.done())
        tok.failAt(line, "frame " + std::to_string(k) + " has " + std::to_string(c) + " values, the hierarchy needs " +
                 std::to_string(channels));
      motion.frames(k, c) = tok.number("frame " + std::to_string(k) + " channel " + std::to_string(c));
    }
    previous_line = line;
  }
  if (!tok.done()) {
    if (tok.line() == previous_line)
      tok.fail("frame " + std::to_string(frames - 1) + " has more than " + std::to_string(channels) + " values");
    tok.fail("more frames than 'Frames: " + std::to_string(frames) + "' (found '" + tok.peek() + "')");
  }
  for (const BvhJoint& j : motion.joints)
    for (size_t c = 0; c < j.channels.size(); ++c)
      if (isRotation(j.channels[c])) motion.frames.col(j.first_channel + c) *= kDegree;
  return motion;
}

BvhMotion readBvh(const std::string& path, const InputLimits& limits) {
  return parseBvh(readTextFile(path, "the BVH file", limits.max_file_bytes,
                               "--max-file-mb of morph and morph_client, InputLimits::max_file_bytes"),
                  path, limits);
}

}  // namespace marionette_morph
