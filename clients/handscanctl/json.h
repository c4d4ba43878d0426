// Messages as JSON for --json: proto field names, every field with its default printed, one
// line (the proto3 JSON mapping: 64-bit integers are strings, enums their names).
#pragma once

#include <google/protobuf/message.h>

#include <nlohmann/json.hpp>
#include <string>

namespace handscan::ctl {

std::string toJson(const google::protobuf::Message& message);
// Keeps the message's field order.
nlohmann::ordered_json toJsonValue(const google::protobuf::Message& message);

}  // namespace handscan::ctl
