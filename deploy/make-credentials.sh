#!/usr/bin/env bash
# make-credentials.sh: the TLS certificates and bearer tokens of handscand's gRPC service
# (service.tls.*, service.tokens in handscand.yaml), made with the openssl command line.
#
#   make-credentials.sh --out DIR [--host NAME]... [--ip ADDR]... [--token NAME:ROLE[:CLIENT]]...
#                       [--client NAME]... [--force]
#
# DIR/ca.crt, ca.key        a private CA (EC P-256, 10 years); kept when present unless --force
# DIR/server.crt, .key      the daemon's certificate, signed by the CA (serverAuth), with every
#                           --host (default: localhost and this host's name) and --ip (default:
#                           127.0.0.1 and ::1) in its subjectAltName; made when absent, when the
#                           CA is new, with --force, and whenever --host or --ip is given
# DIR/clients/NAME.crt,.key a client certificate (clientAuth, CN=NAME) per --client
# DIR/tokens.d/NAME.token   a new random token per --token (32 bytes, 64 hex characters)
# DIR/tokens                `NAME ROLE SHA256HEX` per token (service.tokens): the SHA-256 of
#                           the token's 64 characters; a token given again replaces its line.
#                           NAME:ROLE:CLIENT adds `client=CLIENT`: the token is then accepted
#                           only with the client certificate CLIENT (service.tls.client_ca)
#
# Keys and tokens are mode 0600. Everything is checked before anything is written: a bad
# option changes nothing. Run it as root, then let the daemon read what it needs
# (systemd/README.md): chgrp handscan DIR DIR/server.key DIR/tokens; chmod g+r ...
set -euo pipefail

readonly DAYS=3650
readonly NAME_RE='^[A-Za-z0-9._-]+$'
readonly HOST_RE='^(\*\.)?[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?$'
readonly IPV4_RE='^[0-9]{1,3}(\.[0-9]{1,3}){3}$'
readonly IPV6_RE='^[0-9A-Fa-f:.]+$'

die() {
  echo "make-credentials.sh: $*" >&2
  exit 2
}

usage() {
  sed -n '4,5p' "$0" | sed 's/^# *//' >&2
  exit 2
}

out=""
force=0
hosts=()
ips=()
tokens=()
clients=()
while (($#)); do
  case "$1" in
    --out | --host | --ip | --token | --client)
      (($# >= 2)) || die "$1: missing value"
      case "$1" in
        --out) out="$2" ;;
        --host) hosts+=("$2") ;;
        --ip) ips+=("$2") ;;
        --token) tokens+=("$2") ;;
        --client) clients+=("$2") ;;
      esac
      shift 2
      ;;
    --force)
      force=1
      shift
      ;;
    -h | --help) usage ;;
    *) die "unknown option '$1' (see --help)" ;;
  esac
done

# ---- every input checked before anything is written ---------------------------------------
[[ -n "$out" ]] || die "--out: missing (the folder to write the credentials to)"
command -v openssl >/dev/null || die "openssl: not found (apt-get install openssl)"
san_given=$((${#hosts[@]} + ${#ips[@]}))
if ((${#hosts[@]} == 0)); then
  hosts=(localhost)
  h="$(hostname 2>/dev/null || true)"
  if [[ -n "$h" && "$h" != localhost ]]; then hosts+=("$h"); fi
fi
if ((${#ips[@]} == 0)); then ips=(127.0.0.1 ::1); fi
for h in "${hosts[@]}"; do
  [[ "$h" =~ $HOST_RE ]] || die "--host: expected a host name (got '$h')"
done
for a in "${ips[@]}"; do
  [[ "$a" =~ $IPV4_RE || ("$a" =~ $IPV6_RE && "$a" == *:*) ]] ||
    die "--ip: expected an IPv4 or IPv6 address (got '$a')"
done
declare -A token_role=() token_client=()
token_names=()
for t in "${tokens[@]}"; do
  [[ "$t" == *:* ]] || die "--token: expected NAME:ROLE[:CLIENT] (got '$t')"
  name="${t%%:*}"
  role="${t#*:}"
  client=""
  if [[ "$role" == *:* ]]; then
    client="${role#*:}"
    role="${role%%:*}"
    [[ "$client" =~ $NAME_RE ]] ||
      die "--token $t: CLIENT must be [A-Za-z0-9._-]+, a --client name (got '$client')"
  fi
  [[ "$name" =~ $NAME_RE ]] || die "--token: NAME must be [A-Za-z0-9._-]+ (got '$name')"
  [[ "$role" == operator || "$role" == viewer ]] ||
    die "--token $t: ROLE must be operator or viewer (got '$role')"
  [[ -z "${token_role[$name]+x}" ]] || die "--token: '$name' given twice"
  token_role[$name]="$role"
  token_client[$name]="$client"
  token_names+=("$name")
done
for c in "${clients[@]}"; do
  [[ "$c" =~ $NAME_RE ]] || die "--client: NAME must be [A-Za-z0-9._-]+ (got '$c')"
done
if [[ -e "$out" && ! -d "$out" ]]; then die "--out: '$out' is not a folder"; fi
if ((!force)) && { [[ -e "$out/ca.crt" && ! -e "$out/ca.key" ]] ||
  [[ ! -e "$out/ca.crt" && -e "$out/ca.key" ]]; }; then
  die "--out: '$out' has only one of ca.crt and ca.key: restore the other, or --force a new CA"
fi

# ---- write into a staging folder inside DIR, then move the results into place ---------------
umask 077
mkdir -p "$out"
stage="$(mktemp -d "$out/.make-credentials.XXXXXX")"
trap 'rm -rf "$stage"' EXIT
written=()

cat >"$stage/openssl.cnf" <<'EOF'
[req]
distinguished_name = dn
prompt = no
[dn]
[ca]
basicConstraints = critical, CA:TRUE, pathlen:0
keyUsage = critical, keyCertSign, cRLSign
subjectKeyIdentifier = hash
[server]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = serverAuth
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
subjectAltName = ${ENV::HANDSCAN_SAN}
[client]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = clientAuth
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
export HANDSCAN_SAN=""
ssl() { openssl "$@" 2>"$stage/openssl.err" || die "openssl $1 failed: $(cat "$stage/openssl.err")"; }

newkey() { ssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1"; }

# sign KEY CERT SUBJECT EXTENSIONS: a certificate for KEY signed by the staged or kept CA.
sign() {
  local ca_dir="$out"
  [[ -e "$stage/ca.crt" ]] && ca_dir="$stage"
  ssl req -new -config "$stage/openssl.cnf" -key "$1" -subj "$3" -out "$stage/req.csr"
  ssl x509 -req -in "$stage/req.csr" -CA "$ca_dir/ca.crt" -CAkey "$ca_dir/ca.key" \
    -set_serial "0x$(openssl rand -hex 16)" -days "$DAYS" -sha256 \
    -extfile "$stage/openssl.cnf" -extensions "$4" -out "$2"
  rm -f "$stage/req.csr"
}

new_ca=0
if ((force)) || [[ ! -e "$out/ca.crt" ]]; then
  new_ca=1
  newkey "$stage/ca.key"
  ssl req -x509 -new -config "$stage/openssl.cnf" -extensions ca -key "$stage/ca.key" \
    -subj "/CN=handscan CA ($(hostname 2>/dev/null || echo host))" -days "$DAYS" -sha256 \
    -set_serial "0x$(openssl rand -hex 16)" -out "$stage/ca.crt"
  written+=(ca.crt ca.key)
fi

if ((force || new_ca || san_given)) || [[ ! -e "$out/server.crt" || ! -e "$out/server.key" ]]; then
  san=""
  for h in "${hosts[@]}"; do san+="${san:+,}DNS:$h"; done
  for a in "${ips[@]}"; do san+="${san:+,}IP:$a"; done
  HANDSCAN_SAN="$san"
  newkey "$stage/server.key"
  sign "$stage/server.key" "$stage/server.crt" "/CN=${hosts[0]}" server
  HANDSCAN_SAN=""
  written+=(server.crt server.key)
fi

for c in "${clients[@]}"; do
  mkdir -p "$stage/clients"
  newkey "$stage/clients/$c.key"
  sign "$stage/clients/$c.key" "$stage/clients/$c.crt" "/CN=$c" client
  written+=("clients/$c.crt" "clients/$c.key")
done

if ((${#token_names[@]})); then
  mkdir -p "$stage/tokens.d"
  if [[ -e "$out/tokens" ]]; then
    cp "$out/tokens" "$stage/tokens"
  else
    cat >"$stage/tokens" <<'EOF'
# handscand's bearer tokens (service.tokens), written by make-credentials.sh --token NAME:ROLE.
# One token per line: NAME ROLE SHA256HEX
#   NAME       [A-Za-z0-9._-]+: who calls (logs, the holder of Control)
#   ROLE       operator (every service) or viewer (Monitor and Results only)
#   SHA256HEX  the lowercase hex SHA-256 of the token: of its 64 hex characters, no newline
# The tokens themselves are not kept here (tokens.d/NAME.token); clients send
# `authorization: Bearer TOKEN`. A token made again for NAME replaces NAME's line.
EOF
  fi
  for name in "${token_names[@]}"; do
    token="$(openssl rand -hex 32)"
    (umask 077 && printf '%s\n' "$token" >"$stage/tokens.d/$name.token")
    digest="$(printf %s "$token" | openssl dgst -sha256 -r | cut -d' ' -f1)"
    awk -v n="$name" '$1 != n' "$stage/tokens" >"$stage/tokens.new"
    if [[ -n "${token_client[$name]}" ]]; then
      # Bound: accepted only with the client certificate of that name (service.tls.client_ca).
      printf '%s %s %s client=%s\n' "$name" "${token_role[$name]}" "$digest" \
        "${token_client[$name]}" >>"$stage/tokens.new"
    else
      printf '%s %s %s\n' "$name" "${token_role[$name]}" "$digest" >>"$stage/tokens.new"
    fi
    mv "$stage/tokens.new" "$stage/tokens"
    written+=("tokens.d/$name.token")
  done
  chmod 0640 "$stage/tokens"
  written+=(tokens)
fi

# ---- into place: keys and tokens 0600, certificates 0644 ------------------------------------
for f in "${written[@]}"; do
  case "$f" in
    *.key | *.token) chmod 0600 "$stage/$f" ;;
    *.crt) chmod 0644 "$stage/$f" ;;
  esac
  mkdir -p "$(dirname "$out/$f")"
  mv -f "$stage/$f" "$out/$f"
done
if [[ -d "$out/tokens.d" ]]; then chmod 0700 "$out/tokens.d"; fi

dir="$(cd "$out" && pwd)"
{
  if ((new_ca)); then
    for crt in "$out"/clients/*.crt; do
      [[ -e "$crt" ]] || continue
      c="$(basename "$crt" .crt)"
      if [[ " ${clients[*]} " != *" $c "* ]]; then
        echo "make-credentials.sh: warning: clients/$c.crt is signed by the old CA: make it" \
          "again with --client $c"
      fi
    done
  fi
  if ((${#written[@]})); then
    echo "make-credentials.sh: wrote in $dir:"
    for f in "${written[@]}"; do echo "  $f"; done
  else
    echo "make-credentials.sh: nothing new in $dir (the CA and server certificate are kept)"
  fi
  if [[ " ${written[*]} " == *" server.crt "* ]]; then
    echo "  server.crt names: ${hosts[*]} ${ips[*]}"
  fi
  cat <<EOF
In handscand.yaml (service:), for a network listen address (HOST:PORT):
  tls:
    cert: $dir/server.crt
    key: $dir/server.key
    client_ca: $dir/ca.crt    # only to require client certificates
  tokens: $dir/tokens
Clients trust $dir/ca.crt and send a token from $dir/tokens.d/ (and, with client_ca,
present clients/NAME.crt and .key). The daemon (user handscan) must read server.key and tokens:
  chgrp handscan $dir $dir/server.key $dir/tokens && chmod g+rx $dir && chmod g+r $dir/server.key
EOF
} >&2
