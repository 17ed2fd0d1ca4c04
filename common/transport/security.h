// DDS-Security for a participant (docs/security.md): authentication (PKI-DH), access control
// (signed governance and per-participant permissions) and encryption (AES-GCM-GMAC), all built
// into Debian's Fast DDS 2.9.
//
// A security directory (made by scripts/make_security.sh) holds
//   ca_cert.pem                    identity and permissions CA
//   governance.smime               domain rules, signed by the CA
//   <identity>/cert.pem, key.pem   the participant's certificate and private key
//   <identity>/permissions.smime   what the identity may publish and subscribe, signed by the CA
// where <identity> is the participant's name in the run ("orchestrator", "brain", "body").
//
// Fast DDS reports most mistakes only as "Cannot create participant due to initialization
// error", so the files are checked here first: each must exist, and the certificate must be
// within its validity period now (the one place where wall-clock time matters: it decides
// whether a peer is trusted, never what a run computes).
#pragma once

#include <filesystem>
#include <string>

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>

namespace vorloop::transport {

struct SecurityFiles {
  std::filesystem::path ca_cert;
  std::filesystem::path governance;
  std::filesystem::path cert;
  std::filesystem::path key;
  std::filesystem::path permissions;
};

/// The files of `identity` in `dir` (not checked).
SecurityFiles SecurityFilesFor(const std::filesystem::path& dir, const std::string& identity);

/// Checks the files of `identity` in `dir`: "" if usable, else a message naming the file and what
/// is wrong (missing, unreadable, not a certificate, not yet valid, expired on <date>).
std::string CheckSecurityFiles(const std::filesystem::path& dir, const std::string& identity);

/// Sets the DDS-Security plugin properties of `identity` in `dir` on `qos`. Throws DdsError with
/// CheckSecurityFiles's message when the files are not usable.
void ApplySecurity(const std::filesystem::path& dir, const std::string& identity,
                   eprosima::fastdds::dds::DomainParticipantQos* qos);

}  // namespace vorloop::transport
