#!/usr/bin/env python3
"""Reference driver for langgrasp's JsonLinesArm (protocol version 1).

A simulated arm: it answers every request of docs/arm-protocol.md, keeps a
simulated gripper pose / width / held state, enforces its own workspace
(defence in depth: a move outside it is refused with `unreachable`), and
logs every request it receives. Python 3 standard library only.

Copy it and replace the `simulate_*` functions with calls into your robot's
SDK (ROS, the vendor's Python API, ...): that is the whole integration.

Run by the bridge as a child process (requests on stdin, replies on stdout,
diagnostics on stderr):

    JsonLinesArmConfig::command("python3", ["examples/arm_driver.py", "--log", "arm.log"])

or as a TCP server the bridge connects to:

    python3 examples/arm_driver.py --listen 127.0.0.1:5555

Misbehaviour flags (for testing a client): N counts requests received,
`hello` included; the (N+1)-th request triggers the fault.

    --crash-after N      log the (N+1)-th request, then exit with status 3
    --hang-after N       keep reading and logging but never reply again
    --garbage-after N    answer the (N+1)-th request with a non-JSON line
    --wrong-id-after N   answer the (N+1)-th request with id + 1000
    --object-width W     width of the simulated object between the fingers
                         (0: every close closes on nothing)
    --force-scale F      report F x the requested force on close
    --fail OP:KIND       answer every OP request with ok:false, error kind KIND
"""

import argparse
import json
import math
import socket
import sys

PROTOCOL = 1

DEFAULT_WORKSPACE = {
    "min_m": [-0.6, -0.6, 0.0],
    "max_m": [0.6, 0.6, 0.9],
    "table_height_m": 0.0,
    "min_height_above_table_m": 0.005,
    "max_speed_m_s": 0.2,
    "max_force_n": 30.0,
}

MAX_WIDTH_M = 0.085


def log(msg):
    print(f"arm_driver: {msg}", file=sys.stderr, flush=True)


class Driver:
    def __init__(self, args):
        self.args = args
        self.workspace = json.loads(args.workspace) if args.workspace else DEFAULT_WORKSPACE
        self.count = 0
        self.pose = None
        self.width = MAX_WIDTH_M
        self.holding = False
        self.log_file = open(args.log, "a", encoding="utf-8") if args.log else None
        self.fail = {}
        for spec in args.fail or []:
            op, _, kind = spec.partition(":")
            self.fail[op] = kind

    # ---- simulation (replace these with your robot's SDK) ----

    def simulate_move(self, req):
        pose = req["pose"]
        p = pose["position_m"]
        q = pose["quaternion_xyzw"]
        if len(p) != 3 or len(q) != 4 or not all(math.isfinite(v) for v in p + q):
            return error("driver", reason="malformed pose")
        ws = self.workspace
        inside = all(ws["min_m"][i] <= p[i] <= ws["max_m"][i] for i in range(3))
        if not inside or p[2] < ws["table_height_m"] + ws["min_height_above_table_m"]:
            return error("unreachable", reason=f"{p} is outside the driver's workspace")
        if not (0 < req.get("speed_m_s", 0) <= ws["max_speed_m_s"]):
            return error("unreachable", reason="speed over the driver's limit")
        self.pose = pose
        return {"pose": pose}

    def simulate_open(self, req):
        self.width = min(req.get("width_m", MAX_WIDTH_M), MAX_WIDTH_M)
        self.holding = False
        return {"width_m": self.width}

    def simulate_close(self, req):
        force = req["force_n"]
        if force > self.workspace["max_force_n"]:
            return error("driver", reason="force over the driver's limit")
        w = self.args.object_width
        if w <= 0 or w > self.width:
            self.width = 0.0
            self.holding = False
            return {"width_m": 0.0, "force_n": 0.0, "contact": False}
        self.width = w
        self.holding = True
        return {"width_m": w, "force_n": force * self.args.force_scale, "contact": True}

    def simulate_stop(self, req):
        return {}

    # ---- protocol ----

    def handle(self, req):
        op = req.get("op")
        if op in self.fail:
            kind = self.fail[op]
            extra = {
                "collision": {"with": "table"},
                "wrong-part": {"got": "unknown"},
                "unreachable": {"reason": "simulated"},
                "driver": {"reason": "simulated"},
            }.get(kind, {})
            return error(kind, message=f"simulated {kind}", **extra)
        if op == "hello":
            if req.get("protocol") != PROTOCOL:
                return error("driver", reason=f"protocol {req.get('protocol')} unsupported")
            return {
                "protocol": PROTOCOL,
                "driver": "arm_driver.py (simulated)",
                "workspace": self.workspace,
                "max_width_m": MAX_WIDTH_M,
            }
        if op == "move":
            return self.simulate_move(req)
        if op == "open":
            return self.simulate_open(req)
        if op == "close":
            return self.simulate_close(req)
        if op == "stop":
            return self.simulate_stop(req)
        return error("driver", reason=f"unknown op {op!r}")

    def serve(self, rfile, wfile):
        hung = False
        while True:
            line = rfile.readline()
            if not line:
                log("input closed, exiting")
                return 0
            line = line.strip()
            if not line:
                continue
            if self.log_file:
                self.log_file.write(line + "\n")
                self.log_file.flush()
            self.count += 1
            n = self.count - 1  # requests answered before this one
            try:
                req = json.loads(line)
                rid = req["id"]
            except (ValueError, KeyError, TypeError) as e:
                log(f"bad request {line!r}: {e}")
                continue
            a = self.args
            if hung or (a.hang_after is not None and n >= a.hang_after):
                if not hung:
                    log(f"simulated hang at request {self.count}")
                hung = True
                continue
            if a.crash_after is not None and n >= a.crash_after:
                log(f"simulated crash at request {self.count} ({req.get('op')})")
                return 3
            if a.garbage_after is not None and n == a.garbage_after:
                send(wfile, "this is not json {")
                continue
            reply = self.handle(req)
            if "ok" not in reply:
                reply = {"ok": True, **reply}
            out_id = rid + 1000 if (a.wrong_id_after is not None and n == a.wrong_id_after) else rid
            send(wfile, json.dumps({"id": out_id, **reply}))


def error(kind, message=None, **fields):
    err = {"kind": kind, **fields}
    if message:
        err["message"] = message
    return {"ok": False, "error": err}


def send(wfile, text):
    wfile.write(text + "\n")
    wfile.flush()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--log", help="append every request received to this file (JSON lines)")
    p.add_argument("--listen", help="serve one TCP client on HOST:PORT instead of stdin/stdout")
    p.add_argument("--workspace", help="the driver's workspace as JSON (default: a 1.2 m box)")
    p.add_argument("--crash-after", type=int)
    p.add_argument("--hang-after", type=int)
    p.add_argument("--garbage-after", type=int)
    p.add_argument("--wrong-id-after", type=int)
    p.add_argument("--object-width", type=float, default=0.03)
    p.add_argument("--force-scale", type=float, default=1.0)
    p.add_argument("--fail", action="append", metavar="OP:KIND")
    args = p.parse_args()
    driver = Driver(args)
    if args.listen:
        host, _, port = args.listen.rpartition(":")
        with socket.create_server((host, int(port))) as srv:
            log(f"listening on {srv.getsockname()}")
            conn, peer = srv.accept()
            log(f"client {peer}")
            with conn, conn.makefile("r", encoding="utf-8") as r, conn.makefile("w", encoding="utf-8") as w:
                return driver.serve(r, w)
    return driver.serve(sys.stdin, sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
