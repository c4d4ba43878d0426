#include "daemon/service/tokens.h"

#include <openssl/sha.h>
#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "core/printable.h"

namespace handscan::service {

const char* toString(Role role) {
  return role == Role::kOperator ? "operator" : "viewer";
}

std::string sha256Hex(const std::string& data) {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(data.data()), data.size(), digest);
  std::string hex(2 * SHA256_DIGEST_LENGTH, '0');
  for (int i = 0; i < SHA256_DIGEST_LENGTH; ++i)
    std::snprintf(&hex[2 * i], 3, "%02x", digest[i]);
  return hex;
}

TokenTable TokenTable::load(const std::filesystem::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0)
    throw TokenError(file.string() + ": cannot read the tokens file: " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw TokenError(file.string() + ": not a regular file");
  // Whoever may write the file may add an operator: only its owner (and root) may.
  if (st.st_mode & (S_IWGRP | S_IWOTH)) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw TokenError(file.string() + ": mode " + mode +
                     " lets others write it (and add their own operator): chmod 600 or 640");
  }
  std::ifstream in(file);
  if (!in) throw TokenError(file.string() + ": cannot read the tokens file");
  TokenTable t;
  static const std::regex name_re("[A-Za-z0-9._@-]+"), hash_re("[0-9a-f]{64}");
  std::set<std::string> names;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    std::istringstream ls(line);
    std::string name, role, digest, bound, extra;
    if (!(ls >> name)) continue;
    const std::string at = file.string() + ":" + std::to_string(n) + ": ";
    if (!(ls >> role >> digest) || ((ls >> bound) && (ls >> extra)))
      throw TokenError(at + "expected NAME ROLE SHA256HEX [client=CN] (got '" + printable(line) +
                       "')");
    std::string client;
    if (!bound.empty()) {
      if (bound.rfind("client=", 0) != 0 || bound.size() == 7 ||
          !std::regex_match(bound.substr(7), name_re))
        throw TokenError(at + "expected client=CN, the client certificate's common name (got '" +
                         printable(bound) + "')");
      client = bound.substr(7);
    }
    if (!std::regex_match(name, name_re))
      throw TokenError(at + "name: letters, digits and ._@- only (got '" + printable(name) + "')");
    if (!names.insert(name).second) throw TokenError(at + "name: duplicate '" + name + "'");
    Entry e{name, Role::kViewer, digest, client};
    if (role == "operator")
      e.role = Role::kOperator;
    else if (role != "viewer")
      throw TokenError(at + "role: expected operator or viewer (got '" + printable(role) + "')");
    if (!std::regex_match(digest, hash_re))
      throw TokenError(at + "hash: expected 64 lowercase hex digits, the token's SHA-256 (got '" +
                       printable(digest) + "')");
    t.entries_.push_back(std::move(e));
  }
  return t;
}

std::optional<Caller> TokenTable::find(const std::string& token) const {
  const std::string h = sha256Hex(token);
  for (const auto& e : entries_) {
    // Compared in full whatever the first difference: no timing hint of how much matched.
    unsigned diff = 0;
    for (size_t i = 0; i < h.size(); ++i)
      diff |= static_cast<unsigned>(h[i] ^ e.sha256_hex[i]);
    if (diff == 0) return Caller{e.name, e.role, e.client};
  }
  return std::nullopt;
}

}  // namespace handscan::service
