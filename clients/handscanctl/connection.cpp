#include "clients/handscanctl/connection.h"

#include <pwd.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace handscan::ctl {
namespace {

// Responses up to this size: meshes and full-size previews exceed gRPC's 4 MB default.
constexpr int kMaxMessageBytes = 256 << 20;

std::string readPem(const std::string& option, const std::string& file) {
  std::ifstream f(file, std::ios::binary);
  if (!f)
    throw std::invalid_argument(option + ": cannot read '" + file + "': " + std::strerror(errno));
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string pem = ss.str();
  if (pem.find("-----BEGIN ") == std::string::npos)
    throw std::invalid_argument(option + ": expected a PEM file (got '" + file + "')");
  return pem;
}

// Metadata values are printable ASCII.
bool isMetadataValue(const std::string& s, bool spaces) {
  for (unsigned char c : s)
    if (c < 0x20 || c > 0x7e || (!spaces && c == ' ')) return false;
  return true;
}

}  // namespace

ConnectionOptions defaultConnectionOptions() {
  ConnectionOptions o;
  if (const char* t = std::getenv("HANDSCAN_TARGET"); t && *t) o.target = t;
  if (const char* f = std::getenv("HANDSCAN_TOKEN_FILE"); f && *f) o.token_file = f;
  std::string user;
  if (const char* u = std::getenv("USER"); u && *u) {
    user = u;
  } else if (const passwd* pw = getpwuid(getuid()); pw && pw->pw_name) {
    user = pw->pw_name;
  } else {
    user = std::to_string(getuid());
  }
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) std::strcpy(host, "localhost");
  o.operator_name = user + "@" + host;
  return o;
}

std::string readTokenFile(const std::string& file) {
  std::ifstream f(file);
  if (!f)
    throw std::invalid_argument("--token-file: cannot read '" + file +
                                "': " + std::strerror(errno));
  std::string line;
  std::getline(f, line);
  const auto end = line.find_last_not_of(" \t\r");
  line = end == std::string::npos ? "" : line.substr(0, end + 1);
  const auto begin = line.find_first_not_of(" \t");
  line = begin == std::string::npos ? "" : line.substr(begin);
  if (line.empty())
    throw std::invalid_argument("--token-file: " + file +
                                ": expected the token on the first line (got an empty line)");
  if (!isMetadataValue(line, false))
    throw std::invalid_argument("--token-file: " + file +
                                ": expected a token of printable characters without spaces");
  return line;
}

Connection::Connection(const ConnectionOptions& options) : options_(options) {
  target_ = parseTarget(options_.target);
  if (!(options_.timeout_s > 0) || !std::isfinite(options_.timeout_s))
    throw std::invalid_argument("--timeout: expected a number > 0");
  if (options_.operator_name.empty() || !isMetadataValue(options_.operator_name, true))
    throw std::invalid_argument("--operator: expected printable ASCII (got '" +
                                options_.operator_name + "')");
  if (!options_.token_file.empty()) token_ = readTokenFile(options_.token_file);
  // The daemon names the caller after the token: say so rather than drop --operator silently.
  if (!token_.empty() && options_.operator_given)
    std::fprintf(stderr,
                 "handscanctl: --operator '%s' is not sent with a token: the daemon names you "
                 "after the token\n",
                 options_.operator_name.c_str());
  if (options_.cert.empty() != options_.key.empty())
    throw std::invalid_argument(options_.cert.empty()
                                    ? "--key: needs --cert (the client certificate)"
                                    : "--cert: needs --key (its private key)");

  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (target_.kind == Target::Kind::kUnix) {
    for (const auto& [opt, value] : {std::pair{"--ca", &options_.ca},
                                     {"--cert", &options_.cert},
                                     {"--key", &options_.key},
                                     {"--server-name", &options_.server_name}})
      if (!value->empty())
        throw std::invalid_argument(std::string(opt) +
                                    ": TLS is for HOST:PORT targets (got --target " + target_.text +
                                    ")");
    creds = grpc::InsecureChannelCredentials();
  } else {
    if (options_.ca.empty())
      throw std::invalid_argument(
          "--ca: a TCP target is TLS only: give the server's CA (PEM) for " + target_.text);
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = readPem("--ca", options_.ca);
    if (!options_.cert.empty()) {
      ssl.pem_cert_chain = readPem("--cert", options_.cert);
      ssl.pem_private_key = readPem("--key", options_.key);
    }
    if (!options_.server_name.empty()) args.SetSslTargetNameOverride(options_.server_name);
    creds = grpc::SslCredentials(ssl);
  }
  channel_ = grpc::CreateCustomChannel(target_.grpcAddress(), creds, args);
  control_ = v1::Control::NewStub(channel_);
  monitor_ = v1::Monitor::NewStub(channel_);
  results_ = v1::Results::NewStub(channel_);
}

void Connection::prepare(grpc::ClientContext& ctx, double timeout_s) const {
  if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
  ctx.AddMetadata("handscan-operator", options_.operator_name);
  if (timeout_s > 0)
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6)));
}

}  // namespace handscan::ctl
