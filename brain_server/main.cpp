// brain_server: the spiking cerebellum. This build provides the offline mode (brain/offline.h);
// the DDS server mode is a later issue.
#include <iostream>
#include <string>
#include <vector>

#include "brain_server/offline.h"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    std::cout << vorloop::brain::OfflineUsage();
    return args.empty() ? 2 : 0;
  }
  vorloop::brain::OfflineOptions options;
  const std::string error = vorloop::brain::ParseOfflineArgs(args, &options);
  if (!error.empty()) {
    std::cerr << "error: " << error << "\n" << vorloop::brain::OfflineUsage();
    return 2;
  }
  return vorloop::brain::RunOffline(options, std::cout, std::cerr);
}
