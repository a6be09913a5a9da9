// The BVH reader: hierarchy, offsets, channels in any order, root translation, frames,
// frame time; forward kinematics; errors that name line and token; the real CMU file.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "marionette_morph/io/bvh.hpp"

using namespace marionette_morph;

namespace {
// Root with translation channels in an unusual order, a child whose rotations are
// listed X, Z, Y, and an End Site.
const char* kTwoJoints = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Zposition Xposition Yposition Zrotation Yrotation Xrotation
  JOINT Arm
  {
    OFFSET 0 1 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 2 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
3 1 2 90 0 0 0 0 0
0 0 0 0 0 0 30 45 60
)";

std::string errorOf(const std::string& text) {
  try {
    parseBvh(text, "test.bvh");
  } catch (const MorphError& e) {
    return e.what();
  }
  return "";
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}
}  // namespace

TEST(Bvh, HierarchyChannelsAndFramesAreRead) {
  const BvhMotion m = parseBvh(kTwoJoints, "test.bvh");
  ASSERT_EQ(m.joints.size(), 3u);
  EXPECT_EQ(m.joints[0].name, "Hips");
  EXPECT_EQ(m.joints[1].name, "Arm");
  EXPECT_EQ(m.joints[1].parent, 0);
  EXPECT_TRUE(m.joints[2].end_site);
  EXPECT_EQ(m.joints[2].name, "Arm_end");
  EXPECT_EQ(m.numChannels(), 9);
  EXPECT_EQ(m.numFrames(), 2);
  EXPECT_DOUBLE_EQ(m.frame_time, 0.1);
  EXPECT_EQ(m.joints[1].first_channel, 6);
  EXPECT_NEAR(m.frames(0, 3), M_PI / 2, 1e-15);  // degrees become radians
  EXPECT_DOUBLE_EQ(m.frames(0, 0), 3.0);         // positions stay as they are
}

TEST(Bvh, AByteOrderMarkIsSkipped) {
  // Some exporters write UTF-8 text with a byte-order mark before HIERARCHY.
  const BvhMotion plain = parseBvh(kTwoJoints, "test.bvh");
  const BvhMotion marked = parseBvh(std::string("\xEF\xBB\xBF") + kTwoJoints, "marked.bvh");
  ASSERT_EQ(marked.joints.size(), plain.joints.size());
  EXPECT_EQ(marked.joints[0].name, "Hips");
  EXPECT_EQ(marked.frames, plain.frames);
}

TEST(Bvh, RootTranslationInAnyOrderAndRotationsComposeInListedOrder) {
  const BvhMotion m = parseBvh(kTwoJoints, "test.bvh");
  // Frame 0: root at (x, y, z) = (1, 2, 3) (listed Z X Y), turned 90 degrees about z.
  EXPECT_TRUE(m.localTranslation(0, 0).isApprox(Vector3(1, 2, 3)));
  std::vector<Vector3> p = m.worldPositions(0);
  EXPECT_TRUE(p[0].isApprox(Vector3(1, 2, 3)));
  EXPECT_LT((p[1] - Vector3(1 - 1, 2, 3)).norm(), 1e-12) << p[1].transpose();  // Rz(90) (0,1,0) = (-1,0,0)
  EXPECT_LT((p[2] - Vector3(0, 2 + 2, 3)).norm(), 1e-12) << p[2].transpose();  // Rz(90) (2,0,0) = (0,2,0)
  // Frame 1: the arm's channels X=30, Z=45, Y=60 compose as Rx Rz Ry.
  const double d = M_PI / 180;
  const Matrix3 expected = (Eigen::AngleAxisd(30 * d, Vector3::UnitX()) * Eigen::AngleAxisd(45 * d, Vector3::UnitZ()) *
                            Eigen::AngleAxisd(60 * d, Vector3::UnitY())).toRotationMatrix();
  EXPECT_LT((m.localRotation(1, 1) - expected).norm(), 1e-14);
  p = m.worldPositions(1);
  EXPECT_LT((p[2] - (Vector3(0, 1, 0) + expected * Vector3(2, 0, 0))).norm(), 1e-12);
}

TEST(Bvh, MalformedFilesNameLineAndToken) {
  const std::string good = kTwoJoints;
  struct Case {
    std::string text, expected;
  };
  const std::vector<Case> cases = {
      {"", "test.bvh:1: expected 'HIERARCHY' at the start of a BVH file, found '<end of file>'"},
      {replaced(good, "ROOT Hips\n{", "ROOT Hips\n"), "test.bvh:4: expected '{' after joint Hips, found 'OFFSET'"},
      {replaced(good, "Zrotation Yrotation", "Wrotation Yrotation"), "test.bvh:5: unknown channel 'Wrotation'"},
      {replaced(good, "OFFSET 0 1 0", "OFFSET 0 one 0"), "test.bvh:8: expected a number for the OFFSET of Arm, found 'one'"},
      {replaced(good, "CHANNELS 3 Xrotation", "CHANNELS 7 Xrotation"), "test.bvh:9: joint Arm: CHANNELS count 7 is not 0 to 6"},
      {replaced(good, "    }\n  }\n}", "    }\n  }\n"), "expected 'MOTION'"},
      {replaced(good, "JOINT Arm", "JOINT Hips"), "joint name 'Hips' is used twice"},
      {replaced(good, "Frames: 2", "Frames: 3"), "frame 2 of 3 is missing"},
      {replaced(good, "Frames: 2", "Frames: 1"), "test.bvh:20: more frames than 'Frames: 1'"},
      {replaced(good, "Frame Time: 0.1", "Frame Time: -0.1"), "test.bvh:18: Frame Time: must be > 0 s"},
      {replaced(good, "3 1 2 90 0 0 0 0 0", "3 1 2 90 0 0 0 0"), "test.bvh:19: frame 0 has 8 values, the hierarchy needs 9"},
      {replaced(good, "3 1 2 90 0 0 0 0 0", "3 1 2 90 0 0 0 0 0 7"), "test.bvh:19: frame 0 has more than 9 values"},
      {replaced(good, "0 0 0 0 0 0 30 45 60", "0 0 0 0 0 0 30 nan 60"), "test.bvh:20: expected a number for frame 1 channel 7, found 'nan'"},
  };
  for (const Case& c : cases) {
    const std::string error = errorOf(c.text);
    EXPECT_NE(error.find(c.expected), std::string::npos) << "got: '" << error << "'\nwanted: '" << c.expected << "'";
  }
  EXPECT_NE(errorOf("HIERARCHY\nROOT").find("test.bvh:2:"), std::string::npos);  // truncated: no crash
  try {
    readBvh("/nonexistent/walk.bvh");
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/walk.bvh: cannot open"), std::string::npos);
  }
}

TEST(Bvh, FilesBeyondTheLimitsAreRefusedNamingTheLimitBeforeAnyLargeAllocation) {
  // An absurd frame count: refused at the count (nothing allocated for it).
  std::string error = errorOf(replaced(kTwoJoints, "Frames: 2", "Frames: 2000000000"));
  EXPECT_NE(error.find("test.bvh:"), std::string::npos) << error;
  EXPECT_NE(error.find("beyond the limit of 1000000"), std::string::npos) << error;
  EXPECT_NE(error.find("--max-samples"), std::string::npos) << error;
  // A count within the limit that the file does not hold: the first missing frame.
  error = errorOf(replaced(kTwoJoints, "Frames: 2", "Frames: 900000"));
  EXPECT_NE(error.find("frame 2 of 900000 is missing"), std::string::npos) << error;
  // A hierarchy nested beyond the limit is refused, not followed down the stack.
  std::string deep = "HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n";
  const int depth = 100000;
  for (int k = 1; k < depth; ++k) deep += "JOINT j" + std::to_string(k) + "\n{\nOFFSET 0 0 1\n";
  error = errorOf(deep);
  EXPECT_NE(error.find("beyond the limit of 256 (InputLimits::max_depth)"), std::string::npos) << error;
  // Tighter limits, as the tools' options set them.
  InputLimits limits;
  limits.max_channels = 8;
  try {
    parseBvh(kTwoJoints, "test.bvh", limits);
    ADD_FAILURE() << "9 channels passed a limit of 8";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("more than 8 channels"), std::string::npos) << e.what();
  }
  limits = InputLimits();
  limits.max_file_bytes = 1000;
  try {
    readBvh(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/mocap/cmu-01_01.bvh", limits);
    ADD_FAILURE() << "a file above the size limit was read";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("above the limit of 0.0 MB (--max-file-mb"), std::string::npos) << e.what();
  }
}

TEST(Bvh, AFileThatIsNotRegularIsReadOnlyUpToTheSizeLimit) {
  try {
    readTextFile("/dev/zero", "the BVH file", 1 << 20, "--max-file-mb");
    ADD_FAILURE() << "/dev/zero was read";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/zero: the BVH file is longer than the limit of 1.0 MB (--max-file-mb)"),
              std::string::npos)
        << e.what();
  }
  try {
    readTextFile("/tmp", "the BVH file", 1 << 20, "--max-file-mb");
    ADD_FAILURE() << "a directory was read";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("it is a directory"), std::string::npos) << e.what();
  }
}

TEST(Bvh, TheCmuRecordingIsRead) {
  const BvhMotion m = readBvh(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/mocap/cmu-01_01.bvh");
  EXPECT_EQ(m.numFrames(), 2752);
  EXPECT_NEAR(m.frame_time, 1.0 / 120.0, 1e-6);
  int joints = 0;
  for (const BvhJoint& j : m.joints) joints += !j.end_site;
  EXPECT_EQ(joints, 31);
  EXPECT_EQ(m.numChannels(), 6 + 30 * 3);
  EXPECT_TRUE(m.frames.allFinite());
  // y is up: the head is above the hips and the feet below them, at every tenth frame.
  const int hips = m.jointIndex("Hips"), head = m.jointIndex("Head"), foot = m.jointIndex("LeftFoot");
  ASSERT_GE(head, 0);
  ASSERT_GE(foot, 0);
  for (int k = 0; k < m.numFrames(); k += 10) {
    const std::vector<Vector3> p = m.worldPositions(k);
    EXPECT_GT(p[head].y(), p[hips].y()) << k;
    EXPECT_LT(p[foot].y(), p[hips].y()) << k;
  }
}

TEST(Bvh, TruncatedOrCorruptedFilesGiveErrorsNotCrashes) {
  const std::string good = kTwoJoints;
  int errors = 0;
  for (size_t n = 0; n < good.size(); ++n) {
    try {
      parseBvh(good.substr(0, n), "cut.bvh");
    } catch (const MorphError& e) {
      ++errors;
      EXPECT_EQ(std::string(e.what()).rfind("cut.bvh:", 0), 0u) << e.what();
    }
  }
  EXPECT_GT(errors, static_cast<int>(good.size()) - 40);  // only cuts inside the last frame line can parse
  std::srand(7);
  for (int trial = 0; trial < 300; ++trial) {
    std::string bad = good;
    bad[std::rand() % bad.size()] = "{}x-.9 \n"[std::rand() % 8];
    try {
      parseBvh(bad, "corrupt.bvh");
    } catch (const MorphError&) {
    }
  }
}

namespace {
/// A hand-made recording: the arm's z rotation per frame (degrees), at 120 Hz.
BvhMotion armRecording(const std::vector<double>& arm_z) {
  std::string text = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Arm
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 2 0 0
    }
  }
}
MOTION
)";
  text += "Frames: " + std::to_string(arm_z.size()) + "\nFrame Time: 0.0083333\n";
  for (const double z : arm_z) text += "0 0 0 0 0 0 " + std::to_string(z) + " 5 0\n";
  return parseBvh(text, "arm.bvh");
}

/// Frames of a slow swing (1 degree per frame) starting at `from` degrees.
std::vector<double> swing(double from, int frames, double per_frame = 1.0) {
  std::vector<double> z;
  for (int k = 0; k < frames; ++k) z.push_back(from + per_frame * k);
  return z;
}
}  // namespace

TEST(Bvh, ACalibrationPoseTheMotionLeavesInOneFrameIsDetected) {
  // Frame 0 at the rest pose, the motion from frame 1 on 80 degrees away, swinging 1
  // degree a frame.
  std::vector<double> z = {0.0};
  for (const double v : swing(80.0, 240)) z.push_back(v);
  LeadingPose pose = detectLeadingPose(armRecording(z));
  EXPECT_EQ(pose.frames, 1);
  EXPECT_EQ(pose.joint, "Arm");
  EXPECT_NEAR(pose.jump, 80.0 * M_PI / 180.0, 1e-6);
  EXPECT_NEAR(pose.motion_turn, 1.0 * M_PI / 180.0, 1e-6);
  // The pose held for three frames.
  z.insert(z.begin(), {0.0, 0.0});
  pose = detectLeadingPose(armRecording(z));
  EXPECT_EQ(pose.frames, 3);
}

TEST(Bvh, AMotionThatStartsMovingHasNoLeadingPose) {
  // A smooth start, however fast: 1 and 25 degrees a frame (a 25-degree first step is
  // not a jump when every step is that large).
  EXPECT_EQ(detectLeadingPose(armRecording(swing(0.0, 240))).frames, 0);
  EXPECT_EQ(detectLeadingPose(armRecording(swing(0.0, 240, 25.0))).frames, 0);
  // A small jump (10 degrees) stays: below kLeadingPoseMinJump.
  std::vector<double> z = {0.0};
  for (const double v : swing(10.0, 240, 0.1)) z.push_back(v);
  EXPECT_EQ(detectLeadingPose(armRecording(z)).frames, 0);
  // A jump within kLeadingPoseJumpRatio of the motion's own steps stays.
  z = {0.0};
  for (const double v : swing(40.0, 240, 6.0)) z.push_back(v);
  EXPECT_EQ(detectLeadingPose(armRecording(z)).frames, 0);
  // A recording that holds one pose throughout, or a single frame: nothing to drop.
  EXPECT_EQ(detectLeadingPose(armRecording(std::vector<double>(100, 3.0))).frames, 0);
  EXPECT_EQ(detectLeadingPose(armRecording({0.0})).frames, 0);
}

TEST(Bvh, TheCmuRecordingsStartWithTheirCalibrationPose) {
  for (const char* file : {"cmu-01_01.bvh", "cmu-05_12.bvh"}) {
    const LeadingPose pose = detectLeadingPose(readBvh(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/mocap/" + file));
    EXPECT_EQ(pose.frames, 1) << file;
    EXPECT_GT(pose.jump, kLeadingPoseJumpRatio * pose.motion_turn) << file;
  }
}
