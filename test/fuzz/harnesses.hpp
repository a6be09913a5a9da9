// The fuzz harnesses' bodies: each reader of outside data, fed the fuzzer's bytes. A
// clean refusal (MorphError) is a pass; anything else that escapes (another exception,
// a crash, a sanitizer report, a hang) is a finding. libFuzzer runs them through
// test/fuzz/fuzz_main.cpp (scripts/fuzz); test_fuzz_regressions runs the inputs kept in
// test/fuzz/regressions/<harness>/ through the same functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace marionette_morph {
namespace fuzz {

/// BVH text -> parseBvh, the leading-pose detection, and the puppet's bvh_map.
int bvh(const std::uint8_t* data, std::size_t size);
/// CSV text -> parseSourceCsv.
int csv(const std::uint8_t* data, std::size_t size);
/// A model YAML (beside the paper arm's URDF) -> loadModelDescription and a Model.
int modelYaml(const std::uint8_t* data, std::size_t size);
/// A URDF (named by the paper arm's model YAML) -> loadModelDescription and a Model.
int urdf(const std::uint8_t* data, std::size_t size);
/// A morph configuration YAML for the paper arm -> parseMorphConfig.
int config(const std::uint8_t* data, std::size_t size);
/// An optimizer options YAML -> applyOptions.
int options(const std::uint8_t* data, std::size_t size);
/// A Morph goal deserialized from the bytes (ROS serialization) -> readMorphGoal.
int goalMessage(const std::uint8_t* data, std::size_t size);
/// A Morph goal built field by field from the bytes (valid structure, hostile values)
/// -> readMorphGoal.
int goalFields(const std::uint8_t* data, std::size_t size);

struct Harness {
  const char* name;
  int (*run)(const std::uint8_t*, std::size_t);
};
/// Every harness, by the name scripts/fuzz and the regression directories use.
const std::vector<Harness>& harnesses();

}  // namespace fuzz
}  // namespace marionette_morph
