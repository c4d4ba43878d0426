#!/usr/bin/python3
"""Starts a session on handscand, prints one line per frame set for a few seconds, stops it and
prints its counts.

    PYTHONPATH=clients/python:build/python /usr/bin/python3 \\
        clients/python/examples/start_watch_stop.py --target unix:/run/handscan/handscand.sock \\
        --name demo --rate 30 --raw --seconds 3

Exits 1 with the error (CODE: details) when a call fails."""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from handscan.client import (DEFAULT_TARGET, Client, RpcError, markers_array,  # noqa: E402
                             results_pb2)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--target", default=os.environ.get("HANDSCAN_TARGET", DEFAULT_TARGET),
                   help="unix:PATH or HOST:PORT (TLS) (env HANDSCAN_TARGET; default "
                   "%(default)s)")
    p.add_argument("--token-file", default=os.environ.get("HANDSCAN_TOKEN_FILE"),
                   help="bearer token: the first line of this file (env HANDSCAN_TOKEN_FILE)")
    p.add_argument("--operator", help="operator name (default user@hostname)")
    p.add_argument("--ca", help="CA certificate (PEM) for a HOST:PORT target")
    p.add_argument("--cert", help="client certificate (PEM)")
    p.add_argument("--key", help="client key (PEM)")
    p.add_argument("--server-name", help="name the daemon's certificate carries, if not HOST")
    p.add_argument("--name", default=time.strftime("py-%Y%m%d-%H%M%S"),
                   help="session name (default py-DATE-TIME)")
    p.add_argument("--rate", type=float, default=30.0, help="trigger rate, Hz (default 30)")
    p.add_argument("--raw", action="store_true", help="record the frames in the session store")
    p.add_argument("--seconds", type=float, default=3.0, help="how long to watch (default 3)")
    a = p.parse_args()

    try:
        with Client(a.target, token_file=a.token_file, operator=a.operator, ca=a.ca,
                    cert=a.cert, key=a.key, server_name=a.server_name) as c:
            # Subscribe first, so that the first sets of the session are not missed.
            with c.watch_results(seconds=a.seconds) as results:
                info = c.start_session(a.name, rate_hz=a.rate, record_frames=a.raw)
                print("session %s started at %g Hz: %s" % (info.name, info.rate_hz, info.path))
                try:
                    for r in results:
                        xyz, _ = markers_array(r)
                        valid = sum(1 for s in r.segments if s.valid)
                        print("seq %d %s %.1f ms: %d markers, %d/%d segments%s%s" % (
                            r.seq, results_pb2.Outcome.Name(r.outcome)[8:].lower(), r.latency_ms,
                            len(xyz), valid, len(r.segments),
                            "" if r.processed else " (skipped)",
                            " missing " + ",".join(r.missing_cameras)
                            if r.missing_cameras else ""))
                except BaseException:  # an error or Ctrl-C while watching: stop all the same
                    try:
                        c.stop_session()
                    except RpcError:
                        pass
                    raise
            s = c.stop_session()
            print("session %s: %d triggers, %d complete, %d partial; %d processed, %d skipped; "
                  "%d recorded, %d dropped by the store" % (
                      s.name, s.triggers, s.complete, s.partial, s.processed, s.skipped,
                      s.recorded, s.store_dropped))
    except RpcError as e:
        print("start_watch_stop: %s" % e, file=sys.stderr)
        return 1
    except (OSError, ValueError) as e:
        print("start_watch_stop: %s" % e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
