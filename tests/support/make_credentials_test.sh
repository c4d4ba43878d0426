#!/usr/bin/env bash
# shellcheck disable=SC2016  # the bash -c snippets expand their own arguments
# ctest make_credentials: deploy/make-credentials.sh into a temporary folder, its results
# checked with openssl and sha256sum, and a bad option that must change nothing.
#   make_credentials_test.sh PATH/TO/make-credentials.sh
set -euo pipefail

script="$1"
command -v openssl >/dev/null || {
  echo "SKIP: openssl not installed"
  exit 77
}
work="$(mktemp -d /tmp/handscan-credentials-test.XXXXXX)"
trap 'rm -rf "$work"' EXIT
out="$work/creds"
failures=0
fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}
check() { # check DESCRIPTION COMMAND...: COMMAND must succeed
  local what="$1"
  shift
  if "$@" >"$work/check.out" 2>&1; then echo "ok: $what"; else fail "$what: $(cat "$work/check.out")"; fi
}
mode() { stat -c %a "$1"; }
# Every file's path, mode and contents, to tell whether a run changed anything.
snapshot() { (cd "$out" && find . -printf '%p %m\n' | sort && find . -type f | sort | xargs sha256sum); }

bash "$script" --out "$out" --host rig.test --ip 127.0.0.1 --ip ::1 --token alice:operator \
  --token wall:viewer --client alice 2>"$work/stderr" || {
  cat "$work/stderr" >&2
  fail "the first run failed"
  exit 1
}
check "it says what it wrote and where to point the config" \
  grep -qF "tokens: $out/tokens" "$work/stderr"

check "server.crt is signed by ca.crt" openssl verify -CAfile "$out/ca.crt" "$out/server.crt"
check "clients/alice.crt is signed by ca.crt" \
  openssl verify -CAfile "$out/ca.crt" "$out/clients/alice.crt"
server_text="$(openssl x509 -in "$out/server.crt" -noout -text)"
for want in "IP Address:127.0.0.1" "IP Address:0:0:0:0:0:0:0:1" "DNS:rig.test" \
  "TLS Web Server Authentication"; do
  check "server.crt has $want" grep -qF "$want" <<<"$server_text"
done
check "server.crt does not name the default hosts when --host is given" \
  bash -c '! grep -qF "DNS:localhost" <<<"$1"' _ "$server_text"
check "alice.crt is a client certificate for CN alice" bash -c \
  'openssl x509 -in "$1" -noout -text | grep -qF "TLS Web Client Authentication" &&
   openssl x509 -in "$1" -noout -subject | grep -q "CN *= *alice"' _ "$out/clients/alice.crt"
check "server.key matches server.crt" bash -c \
  '[[ "$(openssl x509 -in "$1/server.crt" -noout -pubkey)" == "$(openssl pkey -in "$1/server.key" -pubout)" ]]' \
  _ "$out"

for f in ca.key server.key clients/alice.key tokens.d/alice.token tokens.d/wall.token; do
  [[ "$(mode "$out/$f")" == 600 ]] || fail "$f: mode $(mode "$out/$f"), expected 600"
done

token_line_ok() { # NAME ROLE: the tokens line holds the SHA-256 of tokens.d/NAME.token
  local token digest
  token="$(cat "$out/tokens.d/$1.token")"
  [[ "$token" =~ ^[0-9a-f]{64}$ ]] || {
    echo "tokens.d/$1.token: not 64 hex characters: '$token'"
    return 1
  }
  digest="$(printf %s "$token" | sha256sum | cut -d' ' -f1)"
  [[ "$(grep -c "^$1 " "$out/tokens")" == 1 ]] || {
    echo "tokens: not exactly one line for $1"
    return 1
  }
  grep -qx "$1 $2 $digest" "$out/tokens" || {
    echo "tokens: no line '$1 $2 $digest' in: $(cat "$out/tokens")"
    return 1
  }
}
check "tokens: alice's line holds the SHA-256 of her token" token_line_ok alice operator
check "tokens: wall's line holds the SHA-256 of its token" token_line_ok wall viewer
check "tokens starts with a comment header" bash -c 'head -1 "$1" | grep -q "^#"' _ "$out/tokens"

# NAME:ROLE:CLIENT binds the token to the client certificate CLIENT.
bash "$script" --out "$out" --token bench:viewer:alice 2>"$work/stderr" ||
  fail "--token bench:viewer:alice failed: $(cat "$work/stderr")"
check "tokens: bench's line is bound to client alice" \
  bash -c 'grep -qE "^bench viewer [0-9a-f]{64} client=alice$" "$1"' _ "$out/tokens"
if bash "$script" --out "$out" --token desk:viewer:'a b' 2>"$work/stderr3"; then
  fail "--token desk:viewer:'a b' was accepted"
fi
check "the bad client's message names it" grep -qF "'a b'" "$work/stderr3"

# A bad role (or name) fails naming it and changes nothing.
before="$(snapshot)"
if bash "$script" --out "$out" --token bob:admin --client carol --force 2>"$work/stderr"; then
  fail "--token bob:admin was accepted"
fi
check "the bad role's message names it" grep -qF "admin" "$work/stderr"
if bash "$script" --out "$out" --token 'b b:viewer' 2>"$work/stderr2"; then
  fail "--token 'b b:viewer' was accepted"
fi
check "the bad name's message names it" grep -qF "'b b'" "$work/stderr2"
[[ "$(snapshot)" == "$before" ]] || fail "a rejected run changed the folder"
[[ ! -e "$out/clients/carol.crt" ]] || fail "a rejected run made clients/carol.crt"

# Again: the CA and server certificate are kept, alice's token replaced, wall's kept.
ca_before="$(openssl x509 -in "$out/ca.crt" -noout -fingerprint -sha256)"
server_before="$(sha256sum <"$out/server.crt")"
wall_line="$(grep '^wall ' "$out/tokens")"
old_alice="$(cat "$out/tokens.d/alice.token")"
bash "$script" --out "$out" --token alice:viewer 2>"$work/stderr" || fail "the second run failed"
[[ "$(openssl x509 -in "$out/ca.crt" -noout -fingerprint -sha256)" == "$ca_before" ]] ||
  fail "the CA was replaced without --force"
[[ "$(sha256sum <"$out/server.crt")" == "$server_before" ]] ||
  fail "server.crt was re-issued without --host, --ip or --force (its names would be lost)"
[[ "$(cat "$out/tokens.d/alice.token")" != "$old_alice" ]] || fail "alice's token was not renewed"
check "tokens: alice's line replaced (now viewer)" token_line_ok alice viewer
[[ "$(grep '^wall ' "$out/tokens")" == "$wall_line" ]] || fail "wall's line changed"

# --force: a new CA, and the server certificate signed by it.
bash "$script" --out "$out" --force 2>"$work/stderr" || fail "the --force run failed"
[[ "$(openssl x509 -in "$out/ca.crt" -noout -fingerprint -sha256)" != "$ca_before" ]] ||
  fail "--force kept the CA"
check "after --force server.crt is signed by the new CA" \
  openssl verify -CAfile "$out/ca.crt" "$out/server.crt"
check "after --force the old client certificate is named in a warning" \
  grep -qF "clients/alice.crt is signed by the old CA" "$work/stderr"
check "without --host the server certificate names localhost" bash -c \
  'openssl x509 -in "$1" -noout -ext subjectAltName | grep -qF "DNS:localhost"' _ "$out/server.crt"

if ((failures)); then
  echo "$failures check(s) failed" >&2
  exit 1
fi
echo "make-credentials.sh: all checks passed"
