// CDR encoding and decoding of fastddsgen-generated message types, as they cross the TF ABI: the
// same bytes as a Fast DDS payload (4-byte encapsulation header + plain CDR). Header-only; needs
// Fast CDR (target fastcdr) and the generated types (vorloop::msgs).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <fastcdr/exceptions/Exception.h>

namespace vorloop::tf {

/// Serializes `msg` into `bytes` (resized; reuses its capacity, so steady-state calls with
/// messages of stable size do not allocate). Returns false (with `error` set) if it fails.
template <class Msg>
bool EncodeCdr(const Msg& msg, std::vector<uint8_t>* bytes, std::string* error = nullptr) {
  bytes->resize(Msg::getCdrSerializedSize(msg) + 4);
  eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(bytes->data()), bytes->size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN,
                             eprosima::fastcdr::Cdr::DDS_CDR);
  try {
    cdr.serialize_encapsulation();
    msg.serialize(cdr);
  } catch (const eprosima::fastcdr::exception::Exception& e) {
    if (error != nullptr) *error = e.what();
    return false;
  }
  bytes->resize(cdr.getSerializedDataLength());
  return true;
}

/// Deserializes CDR bytes into `msg`. Returns false (with `error` set) on malformed input.
template <class Msg>
bool DecodeCdr(std::span<const uint8_t> bytes, Msg* msg, std::string* error = nullptr) {
  // Fast CDR reads through a non-const buffer but never writes to it when deserializing.
  eprosima::fastcdr::FastBuffer buffer(
      const_cast<char*>(reinterpret_cast<const char*>(bytes.data())), bytes.size());
  eprosima::fastcdr::Cdr cdr(buffer, eprosima::fastcdr::Cdr::DEFAULT_ENDIAN,
                             eprosima::fastcdr::Cdr::DDS_CDR);
  try {
    cdr.read_encapsulation();
    msg->deserialize(cdr);
  } catch (const eprosima::fastcdr::exception::Exception& e) {
    if (error != nullptr) *error = e.what();
    return false;
  }
  return true;
}

}  // namespace vorloop::tf
