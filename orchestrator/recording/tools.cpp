#include "orchestrator/recording/tools.h"

#include <chrono>
#include <cstdio>
#include <iomanip>
#include <map>
#include <vector>

#include "common/mcap/mcap.h"
#include "orchestrator/recording/recorder.h"
#include "ros2/ros2_msgs.h"
#include "transfer_functions/host/cdr_codec.h"
#include "vorloop/vorloop_msgs.h"

namespace vorloop::orchestrator::recording {

namespace fs = std::filesystem;

nlohmann::json Inspect(const fs::path& rec) {
  const mcap::Reader r(rec);
  nlohmann::json j;
  j["file"] = rec.string();
  j["size_bytes"] = r.file_size();
  j["library"] = r.header().library;
  j["profile"] = r.header().profile;
  j["used_summary"] = r.used_summary();
  j["truncated"] = r.truncated();
  nlohmann::json issues = nlohmann::json::array();
  for (const mcap::Issue& i : r.issues())
    issues.push_back({{"offset", i.offset}, {"message", i.message}});
  j["issues"] = issues;

  // Message counts and times: the Statistics record if there is one, else a scan of the messages.
  std::map<uint16_t, uint64_t> counts;
  uint64_t total = 0, t0 = 0, t1 = 0;
  if (r.statistics()) {
    counts = r.statistics()->channel_message_counts;
    total = r.statistics()->message_count;
    t0 = r.statistics()->message_start_time;
    t1 = r.statistics()->message_end_time;
  } else {
    bool first = true;
    for (const mcap::Message& m : r.Messages()) {
      ++counts[m.channel->id];
      ++total;
      if (first || m.log_time < t0) t0 = m.log_time;
      if (first || m.log_time > t1) t1 = m.log_time;
      first = false;
    }
  }
  j["message_count"] = total;
  j["start_time_ns"] = t0;
  j["end_time_ns"] = t1;
  j["duration_s"] = static_cast<double>(t1 - t0) * 1e-9;

  nlohmann::json channels = nlohmann::json::array();
  for (const auto& [id, c] : r.channels()) {
    const auto s = r.schemas().find(c.schema_id);
    nlohmann::json cj = {{"id", id},
                         {"topic", c.topic},
                         {"message_encoding", c.message_encoding},
                         {"messages", counts.count(id) ? counts.at(id) : 0}};
    if (s != r.schemas().end()) {
      cj["type"] = s->second.name;
      cj["schema_encoding"] = s->second.encoding;
    }
    channels.push_back(cj);
  }
  j["channels"] = channels;

  std::map<std::string, uint64_t> by_compression;
  uint64_t compressed = 0, uncompressed = 0;
  for (const mcap::ChunkInfo& c : r.chunks()) {
    ++by_compression[c.compression.empty() ? "none" : c.compression];
    compressed += c.compressed_size;
    uncompressed += c.uncompressed_size;
  }
  j["chunks"] = {
      {"count", r.chunks().size()},
      {"compression", by_compression},
      {"compressed_bytes", compressed},
      {"uncompressed_bytes", uncompressed},
      {"ratio",
       compressed > 0 ? static_cast<double>(uncompressed) / static_cast<double>(compressed) : 0.0}};
  nlohmann::json meta = nlohmann::json::object();
  for (const mcap::Metadata& m : r.ReadMetadata()) meta[m.name] = m.entries;
  j["metadata"] = meta;
  nlohmann::json att = nlohmann::json::array();
  for (const mcap::AttachmentInfo& a : r.attachments())
    att.push_back({{"name", a.name}, {"media_type", a.media_type}, {"bytes", a.data_size}});
  j["attachments"] = att;
  return j;
}

int InspectMain(const fs::path& rec, bool json, std::ostream& out, std::ostream& err) {
  nlohmann::json j;
  const auto start = std::chrono::steady_clock::now();
  try {
    j = Inspect(rec);
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 1;
  }
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  j["inspect_seconds"] = secs;
  if (json) {
    out << j.dump(2) << "\n";
    return 0;
  }
  out << "file:        " << rec.string() << " (" << j["size_bytes"].get<uint64_t>() << " bytes"
      << (j["truncated"].get<bool>() ? ", TRUNCATED: run `orchestrator recover`" : "") << ")\n"
      << "library:     " << j["library"].get<std::string>() << "\n"
      << "messages:    " << j["message_count"].get<uint64_t>() << "\n"
      << "time:        " << j["start_time_ns"].get<uint64_t>() * 1e-9 << " s .. "
      << j["end_time_ns"].get<uint64_t>() * 1e-9 << " s (simulated)\n"
      << "chunks:      " << j["chunks"]["count"].get<uint64_t>() << " "
      << j["chunks"]["compression"].dump() << ", "
      << j["chunks"]["uncompressed_bytes"].get<uint64_t>() << " -> "
      << j["chunks"]["compressed_bytes"].get<uint64_t>() << " bytes (ratio " << std::setprecision(3)
      << j["chunks"]["ratio"].get<double>() << ")\n"
      << "channels:\n";
  for (const auto& c : j["channels"])
    out << "  " << std::left << std::setw(22) << c["topic"].get<std::string>() << " "
        << std::setw(34) << c.value("type", std::string("(no schema)")) << " "
        << c.value("schema_encoding", std::string("")) << "/"
        << c["message_encoding"].get<std::string>() << "  " << c["messages"].get<uint64_t>()
        << " msgs\n";
  out << "attachments:\n";
  for (const auto& a : j["attachments"])
    out << "  " << a["name"].get<std::string>() << " (" << a["media_type"].get<std::string>()
        << ", " << a["bytes"].get<uint64_t>() << " bytes)\n";
  out << "metadata:\n";
  for (const auto& [name, entries] : j["metadata"].items()) {
    out << "  [" << name << "]\n";
    for (const auto& [k, v] : entries.items()) {
      std::string s = v.get<std::string>();
      for (char& ch : s)
        if (ch == '\n') ch = ' ';
      if (s.size() > 100) s = s.substr(0, 97) + "...";
      out << "    " << k << " = " << s << "\n";
    }
  }
  for (const auto& i : j["issues"])
    out << "issue at offset " << i["offset"].get<uint64_t>() << ": "
        << i["message"].get<std::string>() << "\n";
  return 0;
}

namespace {

void Num(std::ostream& o, double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  o << buf;
}

/// One CSV row per message; columns per type (docs/recording.md).
class CsvExporter {
 public:
  explicit CsvExporter(std::ostream& out) : out_(out) {}

  bool Row(const std::string& type, const mcap::Message& m, std::string* why) {
    if (type == "vorloop::msg::JointState") return JointStateRow(m, why);
    if (type == "vorloop::msg::BrainOutput") return BrainOutputRow(m, why);
    if (type == "vorloop::msg::JointCommands") return JointCommandsRow(m, why);
    if (type == "vorloop::msg::BrainInput") return BrainInputRow(m, why);
    if (type == kRos2JointStateType) return RosRow(m, why);
    if (m.channel->message_encoding == "json") {
      if (!header_done_) out_ << "window,log_time_ns,json\n";
      header_done_ = true;
      std::string s(m.data.begin(), m.data.end());
      for (char& c : s)
        if (c == '"') c = '\'';
      out_ << m.sequence << "," << m.log_time << ",\"" << s << "\"\n";
      return true;
    }
    *why = "no CSV export for type '" + type + "'";
    return false;
  }

 private:
  bool JointStateRow(const mcap::Message& m, std::string* why) {
    if (!tf::DecodeCdr(m.data, &js_, why)) return false;
    if (!header_done_) {
      out_ << "window,sim_time_ns";
      for (const auto& q : js_.joints())
        out_ << "," << q.joint() << ".position," << q.joint() << ".velocity," << q.joint()
             << ".effort";
      out_ << "\n";
      header_done_ = true;
    }
    out_ << js_.window() << "," << js_.sim_time_ns();
    for (const auto& q : js_.joints()) {
      out_ << ",";
      Num(out_, q.position());
      out_ << ",";
      Num(out_, q.velocity());
      out_ << ",";
      Num(out_, q.effort());
    }
    out_ << "\n";
    return true;
  }
  bool RosRow(const mcap::Message& m, std::string* why) {
    if (!tf::DecodeCdr(m.data, &ros_, why)) return false;
    if (!header_done_) {
      out_ << "sec,nanosec";
      for (const auto& n : ros_.name())
        out_ << "," << n << ".position," << n << ".velocity," << n << ".effort";
      out_ << "\n";
      header_done_ = true;
    }
    out_ << ros_.header().stamp().sec() << "," << ros_.header().stamp().nanosec();
    for (std::size_t i = 0; i < ros_.name().size(); ++i) {
      for (const auto* v : {&ros_.position(), &ros_.velocity(), &ros_.effort()}) {
        out_ << ",";
        if (i < v->size()) Num(out_, (*v)[i]);
      }
    }
    out_ << "\n";
    return true;
  }
  bool BrainOutputRow(const mcap::Message& m, std::string* why) {
    if (!tf::DecodeCdr(m.data, &bo_, why)) return false;
    if (!header_done_) {
      out_ << "window,steps";
      for (const auto& n : bo_.readout_names()) out_ << "," << n;
      for (const auto& p : bo_.populations()) out_ << "," << p.population() << ".spikes";
      out_ << ",stats\n";
      header_done_ = true;
    }
    out_ << bo_.window() << "," << bo_.steps();
    for (double v : bo_.readout_values()) {
      out_ << ",";
      Num(out_, v);
    }
    for (const auto& p : bo_.populations()) {
      uint64_t n = 0;
      for (std::size_t i = 0; i < p.index().size(); ++i)
        n += i < p.multiplicity().size() ? p.multiplicity()[i] : 1;
      out_ << "," << n;
    }
    out_ << ",\"";
    for (std::size_t i = 0; i < bo_.stat_names().size() && i < bo_.stat_values().size(); ++i) {
      out_ << (i ? " " : "") << bo_.stat_names()[i] << "=";
      Num(out_, bo_.stat_values()[i]);
    }
    out_ << "\"\n";
    return true;
  }
  bool JointCommandsRow(const mcap::Message& m, std::string* why) {
    if (!tf::DecodeCdr(m.data, &jc_, why)) return false;
    if (!header_done_) out_ << "window,joint,mode,value\n";
    header_done_ = true;
    for (const auto& c : jc_.commands()) {
      out_ << jc_.window() << "," << c.joint() << "," << static_cast<int>(c.mode()) << ",";
      Num(out_, c.value());
      out_ << "\n";
    }
    return true;
  }
  bool BrainInputRow(const mcap::Message& m, std::string* why) {
    if (!tf::DecodeCdr(m.data, &bi_, why)) return false;
    if (!header_done_) out_ << "window,device,source,rate_hz,weight_stats,injected_spikes\n";
    header_done_ = true;
    for (const auto& d : bi_.devices())
      for (std::size_t i = 0; i < d.rates_hz().size(); ++i) {
        out_ << bi_.window() << "," << d.device() << "," << i << ",";
        Num(out_, d.rates_hz()[i]);
        out_ << "," << (bi_.weight_stats() ? 1 : 0) << "," << bi_.spikes().size() << "\n";
      }
    return true;
  }

  std::ostream& out_;
  bool header_done_{false};
  msg::JointState js_;
  msg::BrainOutput bo_;
  msg::JointCommands jc_;
  msg::BrainInput bi_;
  sensor_msgs::msg::JointState ros_;
};

}  // namespace

int ExportMain(const fs::path& rec, const std::string& topic, std::ostream& out,
               std::ostream& err) {
  try {
    const mcap::Reader r(rec);
    const mcap::Channel* ch = nullptr;
    std::string topics;
    for (const auto& [id, c] : r.channels()) {
      if (c.topic == topic) ch = &c;
      topics += " " + c.topic;
    }
    if (ch == nullptr) {
      err << "error: " << rec.string() << ": no channel with topic '" << topic
          << "' (topics:" << topics << ")\n";
      return 2;
    }
    const auto s = r.schemas().find(ch->schema_id);
    const std::string type = s != r.schemas().end() ? s->second.name : "";
    CsvExporter csv(out);
    for (const mcap::Message& m : r.Messages()) {
      if (m.channel->id != ch->id) continue;
      std::string why;
      if (!csv.Row(type, m, &why)) {
        err << "error: " << rec.string() << ": message " << m.sequence << " of " << topic
            << " (chunk at offset " << m.chunk_offset << "): " << why << "\n";
        return 1;
      }
    }
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

int RecoverMain(const fs::path& rec, const fs::path& out_arg, std::ostream& log,
                std::ostream& err) {
  fs::path out = out_arg;
  if (out.empty()) {
    out = rec;
    out.replace_extension(".recovered.mcap");
  }
  try {
    const mcap::RecoverResult r = mcap::Recover(rec, out);
    log << out.string() << ": " << r.chunks << " chunks, " << r.messages << " messages"
        << (r.input_truncated
                ? " (input cut off at byte " + std::to_string(r.input_stopped_at) + ")"
                : "")
        << "\n";
    for (const mcap::Issue& i : r.issues)
      log << "  input issue at offset " << i.offset << ": " << i.message << "\n";
  } catch (const std::exception& e) {
    err << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace vorloop::orchestrator::recording
