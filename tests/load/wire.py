"""What misbehaving clients put on the wire, by hand: HTTP/2 frames for the gRPC socket (a call
on a connection that is then never read, or garbage), plain sockets, one-shot HTTP requests."""
import http.client
import socket
import time


H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
H2_DATA, H2_HEADERS, H2_RST_STREAM, H2_SETTINGS, H2_GOAWAY = 0, 1, 3, 4, 7


def h2_frame(kind, flags, stream, payload=b""):
    return len(payload).to_bytes(3, "big") + bytes([kind, flags]) + stream.to_bytes(4, "big") + payload


def hpack_int(n, bits):
    top = (1 << bits) - 1
    if n < top:
        return bytes([n])
    out = [top]
    n -= top
    while n >= 128:
        out.append((n & 127) | 128)
        n >>= 7
    out.append(n)
    return bytes(out)


def hpack_literal(name, value):
    """A header field without indexing, its name and value as plain literals (RFC 7541 6.2.2)."""
    name, value = name.encode(), value.encode()
    return b"\x00" + hpack_int(len(name), 7) + name + hpack_int(len(value), 7) + value


def h2_grpc_headers(stream, method, token):
    fields = [(":method", "POST"), (":scheme", "http"), (":path", method), (":authority", "localhost"),
              ("content-type", "application/grpc"), ("te", "trailers")]
    if token:
        fields.append(("authorization", "Bearer " + token))
    return h2_frame(H2_HEADERS, 0x4, stream, b"".join(hpack_literal(k, v) for k, v in fields))


def h2_grpc_message(stream, message):
    return h2_frame(H2_DATA, 0x1, stream, b"\x00" + len(message).to_bytes(4, "big") + message)


def h2_call(method, message, token):
    """A whole connection's opening bytes: preface, SETTINGS, one call on stream 1."""
    return (H2_PREFACE + h2_frame(H2_SETTINGS, 0, 0) + h2_grpc_headers(1, method, token) +
            h2_grpc_message(1, message))


def h2_frame_types(data):
    types, i = [], 0
    while i + 9 <= len(data):
        length = int.from_bytes(data[i:i + 3], "big")
        types.append(data[i + 3])
        i += 9 + length
    return types


def unix_connect(path, timeout=5.0):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    s.connect(path)
    return s


def tcp_connect(port, timeout=5.0):
    return socket.create_connection(("127.0.0.1", port), timeout=timeout)


def http_request(port, method, path, body=None, headers=None, timeout=5.0):
    """(status, body bytes, seconds); status is the exception's repr when there is no answer."""
    t0 = time.monotonic()
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        c.request(method, path, body=body, headers=headers or {})
        r = c.getresponse()
        data = r.read()
        return r.status, data, time.monotonic() - t0
    except (OSError, http.client.HTTPException) as e:
        return repr(e), b"", time.monotonic() - t0
    finally:
        c.close()


def events_request(cookie):
    return f"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\nCookie: {cookie}\r\n\r\n".encode()


def read_head(s, timeout=5.0):
    """The bytes of an HTTP answer up to its head's end (or what came before the timeout)."""
    s.settimeout(timeout)
    data = b""
    try:
        while b"\r\n\r\n" not in data and len(data) < 65536:
            chunk = s.recv(4096)
            if not chunk:
                break
            data += chunk
    except OSError:
        pass
    return data


def http_status_of(head):
    if head.startswith(b"HTTP/1.") and len(head) >= 12:
        try:
            return int(head[9:12])
        except ValueError:
            return None
    return None
