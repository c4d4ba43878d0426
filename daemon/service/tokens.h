// Bearer tokens and their roles, from the file `service.tokens` names (written by
// deploy/make-credentials.sh). One token per line: `NAME ROLE SHA256HEX [client=CN]`, `#`
// starts a comment; with `client=CN` the token is only accepted with a verified client
// certificate whose common name is CN (service.tls.client_ca), so a token copied off one lab PC
// does not work from another;
// ROLE is operator (every service) or viewer (Monitor and Results). The file holds only the
// SHA-256 of each token: tokens are 32 random bytes (64 hex characters), too many to guess, so
// a fast hash is enough and a leaked file gives nobody a token. Clients send
// `authorization: Bearer TOKEN`.
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace handscan::service {

enum class Role { kViewer, kOperator };
const char* toString(Role role);

struct Caller {
  std::string name;  // the token's name; without tokens, what the client says it is
  Role role = Role::kOperator;
  std::string client;  // the client certificate the token is bound to (empty: none)
};

class TokenError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// \context Immutable once loaded: safe from any thread.
class TokenTable {
 public:
  // Throws TokenError("FILE:LINE: what (got 'VALUE')").
  static TokenTable load(const std::filesystem::path& file);
  // The caller a token belongs to; nullopt when it is none of them.
  std::optional<Caller> find(const std::string& token) const;
  size_t size() const { return entries_.size(); }

 private:
  struct Entry {
    std::string name;
    Role role;
    std::string sha256_hex;
    std::string client;
  };
  std::vector<Entry> entries_;
};

std::string sha256Hex(const std::string& data);

}  // namespace handscan::service
