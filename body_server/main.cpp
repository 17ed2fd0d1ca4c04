// body_server: the body engine's process. This issue provides the offline mode only.
#include "body_server/offline.h"

int main(int argc, char** argv) { return vorloop::body::RunBodyServerMain(argc, argv); }
