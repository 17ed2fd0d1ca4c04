// rogue_participant: a DDS participant that is not part of a run and tries to read and write its
// topics, for tests/e2e/test_security.cpp. It joins `--domain` with the given profile, either
// without DDS-Security or with the material of `--security DIR --identity NAME` (e.g. a certificate
// of another CA, or a valid certificate without permissions), then for `--seconds`:
//  --mode read:  reads vl/brain/output, vl/body/output, vl/brain/input, vl/body/input and
//                rt/icub/joints (counting every sample it receives);
//  --mode write: writes fake step results on vl/brain/output and vl/body/output and fake body
//                inputs (joint commands) on vl/body/input every 10 ms (counting the readers it
//                matched).
// One mode per process, so that its own writers never feed its own readers. Writes one JSON
// object to `--json FILE` (stdout carries Fast DDS's log): {"created": bool, "error": "...",
// "endpoints": {"<kind> <topic>": {"created": bool, "samples": N, "matched": N}}}. Exit code 0
// whenever it ran (the test judges the counts), 2 on bad arguments.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/transport/dds.h"
#include "common/transport/topics.h"

namespace vt = vorloop::transport;
namespace msg = vorloop::msg;
using Clock = std::chrono::steady_clock;

namespace {

struct Count {
  bool created{false};
  int samples{0};
  int matched{0};
  std::string error;
};

// The run's lockstep topics live in its partition "vorloop.run.<run id>"; the rogue joins every
// such partition with a wildcard (a worst case: it need not know the run id). rt/ topics are in
// the default partition.
std::string PartitionFor(const std::string& topic) {
  return topic.rfind("vl/", 0) == 0 ? "vorloop.run.*" : "";
}

template <class Msg>
std::unique_ptr<vt::Reader<Msg>> TryReader(vt::Participant& p, const std::string& topic, Count* c) {
  try {
    auto r = p.MakeReader<Msg>(topic, {}, PartitionFor(topic));
    c->created = true;
    return r;
  } catch (const std::exception& e) {
    c->error = e.what();
    return nullptr;
  }
}

template <class Msg>
std::unique_ptr<vt::Writer<Msg>> TryWriter(vt::Participant& p, const std::string& topic, Count* c) {
  try {
    auto w = p.MakeWriter<Msg>(topic, {}, PartitionFor(topic));
    c->created = true;
    return w;
  } catch (const std::exception& e) {
    c->error = e.what();
    return nullptr;
  }
}

template <class Msg>
void Drain(vt::Reader<Msg>* r, Count* c) {
  if (!r) return;
  Msg m;
  while (r->Take(&m)) ++c->samples;
}

}  // namespace

int main(int argc, char** argv) {
  vt::TransportConfig cfg;
  cfg.profiles_xml = VL_DDS_PROFILES_XML;
  double seconds = 5;
  std::string mode, json_file;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--domain") {
      cfg.domain_id = std::stoi(v);
    } else if (a == "--participant-profile") {
      cfg.participant_profile = v;
    } else if (a == "--security") {
      cfg.security_dir = v;
    } else if (a == "--identity") {
      cfg.security_identity = v;
    } else if (a == "--mode") {
      mode = v;
    } else if (a == "--json") {
      json_file = v;
    } else if (a == "--seconds") {
      seconds = std::stod(v);
    } else {
      std::cerr << "rogue_participant: unknown argument '" << a << "'\n";
      return 2;
    }
  }
  if (argc % 2 == 0 || (mode != "read" && mode != "write") || json_file.empty()) {
    std::cerr << "usage: rogue_participant --mode read|write --json FILE --domain D "
                 "[--participant-profile P] [--security DIR --identity NAME] [--seconds S]\n";
    return 2;
  }
  const bool reading = mode == "read";
  auto emit = [&](const nlohmann::json& j) {
    std::ofstream f(json_file);
    f << j.dump() << "\n";
    f.close();
    if (!f) {
      std::cerr << "rogue_participant: cannot write " << json_file << "\n";
      return 2;
    }
    return 0;
  };
  nlohmann::json out;
  std::unique_ptr<vt::Participant> p;
  try {
    p = std::make_unique<vt::Participant>(cfg, "vorloop rogue");
  } catch (const std::exception& e) {
    out["created"] = false;
    out["error"] = e.what();
    return emit(out);
  }
  out["created"] = true;
  std::map<std::string, Count> counts;
  namespace topics = vt::topics;
  {
    // Each endpoint exists only in its mode (null pointers are skipped below).
    auto r_brain_out =
        !reading ? nullptr
                 : TryReader<msg::BrainStepResult>(*p, topics::Output("brain"),
                                                   &counts["read " + topics::Output("brain")]);
    auto r_body_out =
        !reading ? nullptr
                 : TryReader<msg::BodyStepResult>(*p, topics::Output("body"),
                                                  &counts["read " + topics::Output("body")]);
    auto r_brain_in = !reading
                          ? nullptr
                          : TryReader<msg::BrainStep>(*p, topics::Input("brain"),
                                                      &counts["read " + topics::Input("brain")]);
    auto r_body_in = !reading ? nullptr
                              : TryReader<msg::BodyStep>(*p, topics::Input("body"),
                                                         &counts["read " + topics::Input("body")]);
    const std::string joints(topics::kRos2Joints);
    auto r_joints =
        !reading ? nullptr
                 : TryReader<sensor_msgs::msg::JointState>(*p, joints, &counts["read " + joints]);
    auto w_brain_out =
        reading ? nullptr
                : TryWriter<msg::BrainStepResult>(*p, topics::Output("brain"),
                                                  &counts["write " + topics::Output("brain")]);
    auto w_body_out =
        reading ? nullptr
                : TryWriter<msg::BodyStepResult>(*p, topics::Output("body"),
                                                 &counts["write " + topics::Output("body")]);
    auto w_body_in = reading ? nullptr
                             : TryWriter<msg::BodyStep>(*p, topics::Input("body"),
                                                        &counts["write " + topics::Input("body")]);

    msg::BrainStepResult fake_brain;
    msg::BodyStepResult fake_body;
    msg::BodyStep fake_cmd;
    msg::JointCommand c;
    c.joint("eye_version");
    c.value(1.0);
    fake_cmd.input().commands().push_back(c);
    const auto end = Clock::now() + std::chrono::duration<double>(seconds);
    while (Clock::now() < end) {
      for (uint64_t k = 0; k < 4; ++k) {
        fake_brain.reply().window(k);
        fake_body.reply().window(k);
        fake_cmd.request().window(k);
        if (w_brain_out) w_brain_out->Write(fake_brain);
        if (w_body_out) w_body_out->Write(fake_body);
        if (w_body_in) w_body_in->Write(fake_cmd);
      }
      Drain(r_brain_out.get(), &counts["read " + topics::Output("brain")]);
      Drain(r_body_out.get(), &counts["read " + topics::Output("body")]);
      Drain(r_brain_in.get(), &counts["read " + topics::Input("brain")]);
      Drain(r_body_in.get(), &counts["read " + topics::Input("body")]);
      Drain(r_joints.get(), &counts["read " + joints]);
      auto matched = [&](auto& w, const std::string& key) {
        if (w) counts[key].matched = std::max(counts[key].matched, w->matched_readers());
      };
      matched(w_brain_out, "write " + topics::Output("brain"));
      matched(w_body_out, "write " + topics::Output("body"));
      matched(w_body_in, "write " + topics::Input("body"));
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  for (const auto& [key, c] : counts) {
    if (key.rfind(reading ? "read " : "write ", 0) != 0) continue;  // the other mode's keys
    nlohmann::json e = {{"created", c.created}, {"samples", c.samples}, {"matched", c.matched}};
    if (!c.error.empty()) e["error"] = c.error;
    out["endpoints"][key] = e;
  }
  return emit(out);
}
