#include "common/transport/security.h"

#include <cstdio>
#include <ctime>
#include <memory>

#include <openssl/asn1.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include "common/transport/dds.h"

namespace vorloop::transport {
namespace {

std::string Asn1TimeText(const ASN1_TIME* t) {
  struct tm tm {};
  if (ASN1_TIME_to_tm(t, &tm) != 1) return "(unreadable date)";
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%d %H:%M:%S UTC", &tm);
  return buf;
}

// "" if `path` is a PEM certificate valid now, else what is wrong.
std::string CheckCertificate(const std::filesystem::path& path) {
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "r"), &std::fclose);
  if (!f) return "cannot be opened";
  std::unique_ptr<X509, void (*)(X509*)> cert(PEM_read_X509(f.get(), nullptr, nullptr, nullptr),
                                              &X509_free);
  if (!cert) return "is not a PEM X.509 certificate";
  const ASN1_TIME* not_before = X509_get0_notBefore(cert.get());
  const ASN1_TIME* not_after = X509_get0_notAfter(cert.get());
  if (X509_cmp_current_time(not_before) >= 0)
    return "is not valid yet (not before " + Asn1TimeText(not_before) + ")";
  if (X509_cmp_current_time(not_after) <= 0)
    return "expired on " + Asn1TimeText(not_after) + " (make a new one: scripts/make_security.sh)";
  return "";
}

std::string FileUri(const std::filesystem::path& p) {
  // Fast DDS accepts only file:// + an absolute path ("file:/abs" and bare paths are refused).
  return "file://" + std::filesystem::absolute(p).lexically_normal().string();
}

}  // namespace

SecurityFiles SecurityFilesFor(const std::filesystem::path& dir, const std::string& identity) {
  SecurityFiles f;
  f.ca_cert = dir / "ca_cert.pem";
  f.governance = dir / "governance.smime";
  f.cert = dir / identity / "cert.pem";
  f.key = dir / identity / "key.pem";
  f.permissions = dir / identity / "permissions.smime";
  return f;
}

std::string CheckSecurityFiles(const std::filesystem::path& dir, const std::string& identity) {
  const SecurityFiles f = SecurityFilesFor(dir, identity);
  const std::string where =
      "DDS-Security directory '" + dir.string() + "' (identity '" + identity + "'): ";
  for (const auto* p : {&f.ca_cert, &f.governance, &f.cert, &f.key, &f.permissions}) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(*p, ec))
      return where + "file '" + p->string() +
             "' does not exist (expected the layout written by scripts/make_security.sh)";
  }
  for (const auto* p : {&f.ca_cert, &f.cert}) {
    const std::string why = CheckCertificate(*p);
    if (!why.empty()) return where + "certificate '" + p->string() + "' " + why;
  }
  return "";
}

void ApplySecurity(const std::filesystem::path& dir, const std::string& identity,
                   eprosima::fastdds::dds::DomainParticipantQos* qos) {
  const std::string why = CheckSecurityFiles(dir, identity);
  if (!why.empty()) throw DdsError(why);
  const SecurityFiles f = SecurityFilesFor(dir, identity);
  auto& props = qos->properties().properties();
  // The plugin names must be exact: a misspelled access plugin silently turns access control and
  // encryption off while authentication still succeeds (tests/e2e/test_security.cpp checks the
  // rogue cases for that reason).
  props.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_ca", FileUri(f.ca_cert));
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.identity_certificate", FileUri(f.cert));
  props.emplace_back("dds.sec.auth.builtin.PKI-DH.private_key", FileUri(f.key));
  props.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions_ca",
                     FileUri(f.ca_cert));
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.governance", FileUri(f.governance));
  props.emplace_back("dds.sec.access.builtin.Access-Permissions.permissions",
                     FileUri(f.permissions));
  props.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

}  // namespace vorloop::transport
