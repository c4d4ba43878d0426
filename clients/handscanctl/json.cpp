#include "clients/handscanctl/json.h"

#include <google/protobuf/util/json_util.h>

#include <stdexcept>

namespace handscan::ctl {

std::string toJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions o;
  o.always_print_primitive_fields = true;
  o.preserve_proto_field_names = true;
  o.add_whitespace = false;
  std::string s;
  const auto status = google::protobuf::util::MessageToJsonString(message, &s, o);
  if (!status.ok())
    throw std::runtime_error("JSON of " + message.GetTypeName() + ": " + status.ToString());
  return s;
}

nlohmann::ordered_json toJsonValue(const google::protobuf::Message& message) {
  return nlohmann::ordered_json::parse(toJson(message));
}

}  // namespace handscan::ctl
