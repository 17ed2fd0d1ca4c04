// Fuzz target: the MCAP reader (common/mcap, vorloop::mcap::Reader): open (summary or scan), every
// message, attachment and metadata record, with and without the summary.
#include "common/mcap/mcap.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::filesystem::path file = vorloop::fuzz::WriteInput(data, size, ".mcap");
  for (const bool use_summary : {true, false}) {
    try {
      vorloop::mcap::ReaderOptions options;
      options.use_summary = use_summary;
      const vorloop::mcap::Reader reader(file, options);
      size_t bytes = 0;
      for (const vorloop::mcap::Message& m : reader.Messages()) bytes += m.data.size();
      for (const auto& a : reader.attachments()) bytes += reader.ReadAttachment(a).data.size();
      bytes += reader.ReadMetadata().size();
      (void)bytes;
    } catch (const vorloop::mcap::Error&) {
    }
  }
  return 0;
}
