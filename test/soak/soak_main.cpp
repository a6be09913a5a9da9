// The soak program (run by hand against a running server; test/soak.test runs a
// shortened form):
//   rosrun marionette_morph soak_morph_server [--goals 500] [--clients 3]
//          [--action /morph_server/morph] [--node /morph_server] [--seed 1]
// Prints the figures; exit 0 if every goal ended as its kind calls for and the server's
// resident memory grew by less than 5 MB after warm-up with no file descriptor or thread
// more, 1 otherwise, 2 on a bad argument.
#include <cstdlib>
#include <string>

#include "soak.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "soak", ros::init_options::AnonymousName);
  marionette_morph::soak::Settings settings;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::printf("usage: soak_morph_server [--goals N] [--clients N] [--action NAME] [--node NAME] [--seed N]\n"
                  "Sends N goals (500) from several clients (3) to a running morph server and checks\n"
                  "every ending, the server's memory, descriptors and threads (exit 1 on any fault).\n"
                  "example (with roslaunch marionette_morph morph.launch running):\n"
                  "  soak_morph_server --goals 500 --clients 3\n");
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "soak: %s needs a value\n", arg.c_str());
      return 2;
    }
    const std::string value = argv[++i];
    if (arg == "--goals") settings.goals = std::atoi(value.c_str());
    else if (arg == "--clients") settings.clients = std::atoi(value.c_str());
    else if (arg == "--action") settings.action = value;
    else if (arg == "--node") settings.server_node = value;
    else if (arg == "--seed") settings.seed = static_cast<unsigned>(std::atoi(value.c_str()));
    else {
      std::fprintf(stderr, "soak: unknown argument '%s'\n", arg.c_str());
      return 2;
    }
  }
  if (settings.goals < 1 || settings.clients < 1) {
    std::fprintf(stderr, "soak: --goals and --clients must be >= 1\n");
    return 2;
  }
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const marionette_morph::soak::Result r = marionette_morph::soak::run(settings);
  marionette_morph::soak::print(r);
  const bool held = r.wrong.empty() && r.server_pid > 0 && r.end.resident_mb - r.warm.resident_mb < 5.0 &&
                    r.end.file_descriptors <= r.warm.file_descriptors && r.end.threads <= r.warm.threads;
  if (r.server_pid <= 0) std::fprintf(stderr, "soak: the server's pid is unknown (%s)\n", settings.server_node.c_str());
  return held ? 0 : 1;
}
