// The inputs kept from fuzzing (test/fuzz/regressions/<harness>/, each a finding that
// was fixed, or a seed) run through the harnesses in the normal build: each must be
// refused cleanly or read, never crash or throw anything but the readers' MorphError.
#include <dirent.h>
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "fuzz/harnesses.hpp"

using namespace marionette_morph;

TEST(FuzzRegressions, EveryKeptInputIsReadOrRefusedCleanly) {
  int inputs = 0;
  for (const fuzz::Harness& harness : fuzz::harnesses()) {
    const std::string dir = std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/test/fuzz/regressions/" + harness.name;
    DIR* d = ::opendir(dir.c_str());
    if (!d) continue;
    while (const dirent* e = ::readdir(d)) {
      if (e->d_name[0] == '.') continue;
      std::ifstream in(dir + "/" + e->d_name, std::ios::binary);
      std::stringstream bytes;
      bytes << in.rdbuf();
      const std::string data = bytes.str();
      EXPECT_NO_THROW(harness.run(reinterpret_cast<const std::uint8_t*>(data.data()), data.size()))
          << harness.name << "/" << e->d_name;
      ++inputs;
    }
    ::closedir(d);
  }
  EXPECT_GT(inputs, 0) << "no kept inputs found";
  std::printf("%d kept inputs read or refused cleanly\n", inputs);
}
