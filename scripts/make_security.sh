#!/usr/bin/env bash
# Creates DDS-Security material for a vorloop run (docs/security.md):
#
#   scripts/make_security.sh DIR [NAME:ROLE ...] [--days N] [--ca CADIR]
#
# NAME:ROLE are the run's server participants (default: brain:brain body:body); the orchestrator
# always gets an identity. Writes
#   DIR/ca_cert.pem, DIR/ca_key.pem   the CA that signs identities, governance and permissions
#   DIR/governance.xml + .smime       authentication required, every topic's data encrypted (AES-GCM)
#   DIR/<name>/cert.pem, key.pem      the participant's identity (ECDSA P-256)
#   DIR/<name>/permissions.xml + .smime
#                                     what it may publish and subscribe (below)
# Permissions (publish = write, subscribe = read), by role:
#   orchestrator: writes vl/*/input, vl/*/state_request, vl/shutdown, vl/hold, vl/control/*,
#                 rt/clock;
#                 reads every vl/* and rt/* topic.
#   brain NAME:   writes vl/NAME/output, vl/NAME/hello, vl/NAME/state_reply; reads vl/NAME/*,
#                 vl/shutdown, vl/hold.
#   body NAME:    the same for NAME, and writes rt/icub/joints (the ROS 2 JointState).
# --ca CADIR signs with the CA of an earlier DIR (its ca_cert.pem and ca_key.pem) instead of making
# a new one, e.g. to add a participant to existing material.
# DIR must not exist or be empty (existing keys are never overwritten).
set -euo pipefail

usage() {
  echo "usage: scripts/make_security.sh DIR [NAME:ROLE ...] [--days N] [--ca CADIR]" >&2
  exit 2
}
[ $# -ge 1 ] || usage
dir=$1
shift
days=3650
ca_dir=""
participants=()
while [ $# -gt 0 ]; do
  case $1 in
    --days)
      [ $# -ge 2 ] || usage
      days=$2
      shift 2
      ;;
    --ca)
      [ $# -ge 2 ] || usage
      ca_dir=$(cd "$2" && pwd)
      [ -f "$ca_dir/ca_cert.pem" ] && [ -f "$ca_dir/ca_key.pem" ] || {
        echo "make_security.sh: --ca $2: expected ca_cert.pem and ca_key.pem there" >&2
        exit 2
      }
      shift 2
      ;;
    *:brain | *:body)
      participants+=("$1")
      shift
      ;;
    *)
      echo "make_security.sh: '$1': expected NAME:brain, NAME:body or --days N" >&2
      exit 2
      ;;
  esac
done
[ ${#participants[@]} -gt 0 ] || participants=(brain:brain body:body)
command -v openssl >/dev/null || {
  echo "make_security.sh: openssl not found (Debian package openssl)" >&2
  exit 2
}
if [ -e "$dir" ] && [ -n "$(ls -A "$dir")" ]; then
  echo "make_security.sh: '$dir' exists and is not empty; refusing to overwrite keys" >&2
  exit 2
fi
mkdir -p "$dir"
umask 077
cd "$dir"

# The permissions validity is an XML dateTime; the grant spans the certificates' lifetime.
not_before=$(date -u -d "-1 day" +%Y-%m-%dT%H:%M:%S)  # a day early: hosts whose clocks lag a little
not_after=$(date -u -d "+${days} days" +%Y-%m-%dT%H:%M:%S)

if [ -n "$ca_dir" ]; then
  cp "$ca_dir/ca_cert.pem" "$ca_dir/ca_key.pem" .
else
  openssl ecparam -name prime256v1 -genkey -noout -out ca_key.pem
  # No keyUsage on the CA: a CA limited to keyCertSign,cRLSign cannot sign the permissions
  # ("unsuitable certificate purpose").
  openssl req -x509 -new -key ca_key.pem -sha256 -days "$days" \
    -subj "/C=DE/O=vorloop/CN=vorloop CA" -out ca_cert.pem 2>/dev/null
fi

sign() { # sign FILE.xml -> FILE.smime (-text is required for Fast DDS to verify it)
  openssl smime -sign -text -in "$1.xml" -out "$1.smime" -signer ca_cert.pem -inkey ca_key.pem
}

# Data protection ENCRYPT: every sample's payload of every topic is encrypted and authenticated
# (AES-GCM) with its writer's key. Metadata (submessage) protection NONE: encrypting every DATA,
# HEARTBEAT, ACKNACK and GAP as well cost 35-50 % of the 60-trial wall time over UDP (1-8 % without
# it; docs/security.md, "Cost"); the submessage headers then travel in clear.
cat >governance.xml <<'EOF'
<?xml version="1.0" encoding="utf-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range><min>0</min><max>232</max></id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>NONE</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign governance

# topics T... -> <topics><topic>T</topic>...</topics><partitions>*</partitions>. A rule without
# <partitions> covers only the default partition; "*" covers it and any partition a run uses.
topics() {
  printf '<topics>'
  for t in "$@"; do printf '<topic>%s</topic>' "$t"; done
  printf '</topics><partitions><partition>*</partition></partitions>'
}

identity() { # identity NAME PUBLISH_TOPICS SUBSCRIBE_TOPICS
  local name=$1 pub=$2 sub=$3
  mkdir -p "$name"
  openssl ecparam -name prime256v1 -genkey -noout -out "$name/key.pem"
  openssl req -new -key "$name/key.pem" -subj "/C=DE/O=vorloop/CN=$name" -out "$name/csr.pem"
  printf 'basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyAgreement\n' >"$name/ext.cnf"
  openssl x509 -req -in "$name/csr.pem" -CA ca_cert.pem -CAkey ca_key.pem -CAcreateserial \
    -days "$days" -sha256 -extfile "$name/ext.cnf" -out "$name/cert.pem" 2>/dev/null
  rm -f "$name/csr.pem" "$name/ext.cnf"
  # Fast DDS compares subject names in RFC 2253 order (CN first).
  local subject
  subject=$(openssl x509 -noout -subject -nameopt RFC2253 -in "$name/cert.pem" | sed 's/^subject=//')
  cat >"$name/permissions.xml" <<EOF
<?xml version="1.0" encoding="utf-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="vorloop_$name">
      <subject_name>$subject</subject_name>
      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish>$pub</publish>
        <subscribe>$sub</subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  sign "$name/permissions"
}

identity orchestrator \
  "$(topics 'vl/*/input' 'vl/*/state_request' vl/shutdown vl/hold 'vl/control/*' rt/clock)" \
  "$(topics 'vl/*' 'rt/*')"
for p in "${participants[@]}"; do
  name=${p%%:*}
  role=${p##*:}
  if [ "$name" = orchestrator ] || [ -z "$name" ]; then
    echo "make_security.sh: '$p': a server cannot be named '$name'" >&2
    exit 2
  fi
  pub=("vl/$name/output" "vl/$name/hello" "vl/$name/state_reply")
  [ "$role" = body ] && pub+=(rt/icub/joints)
  identity "$name" "$(topics "${pub[@]}")" "$(topics "vl/$name/*" vl/shutdown vl/hold)"
done
rm -f ca_cert.srl
echo "make_security.sh: wrote $dir (CA, governance, identities: orchestrator ${participants[*]})"
