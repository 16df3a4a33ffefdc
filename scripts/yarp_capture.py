#!/usr/bin/env python3
"""Record real YARP 3 wire traffic with a TCP man-in-the-middle proxy (stdlib only).

The Rust YARP adapter (yarp/) is tested against bytes captured from a real YARP 3.5;
this script produces those captures (yarp/golden/*.hex, format in yarp/golden/README.md).

How the proxy works: it listens on 127.0.0.1:<free port>, optionally registers a port
name for that socket in the YARP name server (raw text protocol, one line:
"NAME_SERVER register /name tcp 127.0.0.1 PORT\\n", the reply lines end with a line
starting with '*'), and forwards every accepted connection to a target address (given
directly, or looked up by port name in the name server). All bytes in both directions
are recorded with timestamps.  On exit the name is unregistered again.

Sub-commands:
  proxy    run one proxy until Ctrl-C / --duration / --max-conns, write a .hex file
  ns       send one raw text command to the name server and print the reply
  dump     print a .hex file with an ASCII column (for reading captures)
  decode   explain a .hex file: tcp carrier header/index/acks, port command, Bottle contents
  all      start a private yarpserver + fake boards, make every golden capture,
           stop everything again (this is how yarp/golden/ was produced)

Examples:
  yarp_capture.py ns --ns 127.0.0.1:10000 query /icub/right_arm/rpc:i
  yarp_capture.py proxy --ns 127.0.0.1:10000 --name /proxy --target /icub/right_arm/rpc:i --out a.hex
  yarp_capture.py dump yarp/golden/rpc_get_axes.hex
  yarp_capture.py decode yarp/golden/state_stream.hex
  yarp_capture.py all --out yarp/golden --socket 10350

Everything is bound to / connects to 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

LOOPBACK = "127.0.0.1"

# --------------------------------------------------------------------------- name server


def ns_command(ns: tuple[str, int], line: str, timeout: float = 5.0) -> list[str]:
    """Send one text-mode name server command, return the reply lines (incl. '*** end')."""
    with socket.create_connection(ns, timeout=timeout) as s:
        s.sendall(line.rstrip("\n").encode() + b"\n")
        buf = b""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            chunk = s.recv(4096)
            if not chunk:
                break
            buf += chunk
            lines = buf.decode(errors="replace").replace("\r", "").split("\n")
            if any(ln.startswith("*") for ln in lines):
                break
    return [ln for ln in buf.decode(errors="replace").replace("\r", "").split("\n") if ln]


def ns_query(ns: tuple[str, int], name: str) -> tuple[str, int] | None:
    for ln in ns_command(ns, f"NAME_SERVER query {name}"):
        m = re.search(r"\bip (\S+) port (\d+)", ln)
        if ln.startswith("registration") and m and int(m.group(2)) > 0:
            return m.group(1), int(m.group(2))
    return None


def parse_addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return (host or LOOPBACK), int(port)


# --------------------------------------------------------------------------- recording


class Recording:
    """Thread-safe record of all connections through one proxy."""

    def __init__(self, title: str, gap_ms: float):
        self.title = title
        self.gap = gap_ms / 1000.0
        self.lock = threading.Lock()
        self.t0 = time.time()
        self.conns: list[dict] = []  # each: {peer, t, events:[[t, dir, bytearray]], notes}

    def new_conn(self, peer: str) -> dict:
        with self.lock:
            c = {"id": len(self.conns) + 1, "peer": peer, "t": time.time(), "events": [], "notes": [],
                 "last": 0.0}
            self.conns.append(c)
            return c

    def add(self, conn: dict, direction: str, data: bytes) -> None:
        now = time.time()
        with self.lock:
            ev = conn["events"]
            if ev and ev[-1][1] == direction and now - conn["last"] < self.gap:
                ev[-1][2].extend(data)
            else:
                ev.append([now, direction, bytearray(data)])
            conn["last"] = now

    def note(self, conn: dict, text: str) -> None:
        with self.lock:
            conn["notes"].append((time.time(), text))

    def data_lines(self, conn: dict, direction: str | None = None) -> int:
        with self.lock:
            return sum(1 for e in conn["events"] if direction is None or e[1] == direction)

    def render(self, header: list[str]) -> str:
        out = [f"# {self.title}"] + [f"# {h}" for h in header]
        out.append("# format: '>' = client->server (towards the proxied target), '<' = server->client;")
        out.append("#   space-separated hex bytes; a new line starts at every direction change and after")
        out.append(f"#   an idle gap >= {self.gap * 1000:g} ms in the same direction (concatenate consecutive")
        out.append("#   same-direction lines to get the byte stream). '#' lines are comments;")
        out.append("#   '# t=+S.SSSSSS' gives the time of the first byte of the next line, seconds since")
        out.append("#   the connection was accepted.")
        with self.lock:
            for c in self.conns:
                out.append(f"# connection {c['id']} from {c['peer']} at "
                           f"{time.strftime('%Y-%m-%dT%H:%M:%S', time.gmtime(c['t']))}"
                           f".{int((c['t'] % 1) * 1e6):06d}Z")
                items = [(e[0], 0, e) for e in c["events"]] + [(n[0], 1, n) for n in c["notes"]]
                items.sort(key=lambda x: (x[0], x[1]))
                for t, kind, item in items:
                    if kind == 0:
                        out.append(f"# t=+{t - c['t']:.6f} n={len(item[2])}")
                        out.append(item[1] + " " + " ".join(f"{b:02x}" for b in item[2]))
                    else:
                        out.append(f"# t=+{t - c['t']:.6f} {item[1]}")
        return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- proxy


class Proxy:
    """Listen on 127.0.0.1, forward each connection to target, record both directions."""

    def __init__(self, target: tuple[str, int], out: Path | None, title: str, gap_ms: float = 2.0,
                 ns: tuple[str, int] | None = None, name: str | None = None, listen_port: int = 0,
                 max_lines: int = 0, header: list[str] | None = None):
        self.target = target
        self.out = out
        self.ns = ns
        self.name = name
        self.max_lines = max_lines
        self.rec = Recording(title, gap_ms)
        self.header = header or []
        self.lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.lsock.bind((LOOPBACK, listen_port))
        self.lsock.listen(8)
        self.port = self.lsock.getsockname()[1]
        self.stopping = threading.Event()
        self.threads: list[threading.Thread] = []
        self.open_socks: list[socket.socket] = []
        self.done_conns = 0
        self.lock = threading.Lock()
        self.registered = False

    # -- name server
    def register(self) -> list[str]:
        assert self.ns and self.name
        reply = ns_command(self.ns, f"NAME_SERVER register {self.name} tcp {LOOPBACK} {self.port}")
        got = ns_query(self.ns, self.name)
        if got != (LOOPBACK, self.port):
            raise RuntimeError(f"registration of {self.name} failed: {reply} / query {got}")
        self.registered = True
        return reply

    def unregister(self) -> None:
        if self.registered and self.ns and self.name:
            try:
                ns_command(self.ns, f"NAME_SERVER unregister {self.name}")
            except OSError:
                pass
            self.registered = False

    # -- forwarding
    def start(self) -> "Proxy":
        t = threading.Thread(target=self._accept_loop, daemon=True)
        t.start()
        self.threads.append(t)
        return self

    def _accept_loop(self) -> None:
        self.lsock.settimeout(0.2)
        while not self.stopping.is_set():
            try:
                cs, peer = self.lsock.accept()
            except socket.timeout:
                continue
            except OSError:
                break
            t = threading.Thread(target=self._serve, args=(cs, peer), daemon=True)
            t.start()
            self.threads.append(t)

    def _serve(self, cs: socket.socket, peer) -> None:
        conn = self.rec.new_conn(f"{peer[0]}:{peer[1]}")
        try:
            ts = socket.create_connection(self.target, timeout=5)
        except OSError as e:
            self.rec.note(conn, f"cannot reach target {self.target}: {e}")
            cs.close()
            return
        for s in (cs, ts):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
        with self.lock:
            self.open_socks += [cs, ts]
        pair = {cs: (ts, ">", "client"), ts: (cs, "<", "server")}
        live = [cs, ts]
        while live and not self.stopping.is_set():
            r, _, _ = select.select(live, [], [], 0.1)
            for s in r:
                dst, d, who = pair[s]
                try:
                    data = s.recv(65536)
                except OSError as e:
                    data = b""
                    self.rec.note(conn, f"{who} recv error {e}")
                if not data:
                    self.rec.note(conn, f"EOF from {who}")
                    live.remove(s)
                    try:
                        dst.shutdown(socket.SHUT_WR)
                    except OSError:
                        pass
                    continue
                self.rec.add(conn, d, data)
                try:
                    dst.sendall(data)
                except OSError as e:
                    self.rec.note(conn, f"send to {'server' if d == '>' else 'client'} failed: {e}")
                    live = []
                    break
            if self.max_lines and self.rec.data_lines(conn) >= self.max_lines:
                self.rec.note(conn, f"proxy closed both sides after {self.max_lines} lines")
                break
        for s in (cs, ts):
            try:
                s.close()
            except OSError:
                pass
        with self.lock:
            self.done_conns += 1
        self.flush()

    def flush(self) -> None:
        if self.out:
            hdr = [f"proxy 127.0.0.1:{self.port}" + (f" registered as {self.name}" if self.name else "")
                   + f" -> target {self.target[0]}:{self.target[1]}"] + self.header
            tmp = self.out.with_suffix(".tmp")
            tmp.write_text(self.rec.render(hdr))
            tmp.replace(self.out)

    def stop(self) -> None:
        self.stopping.set()
        try:
            self.lsock.close()
        except OSError:
            pass
        for t in self.threads:
            t.join(timeout=2)
        with self.lock:
            for s in self.open_socks:
                try:
                    s.close()
                except OSError:
                    pass
        self.unregister()
        self.flush()


from yarp_wire import Buf, decode_bottle, decode_file, dump, encode_bottle  # noqa: E402


class RpcClient:
    """Tiny from-scratch YARP rpc client following the golden bytes (tcp carrier with acks)."""

    def __init__(self, addr: tuple[str, int], name: str = "/capture/rpc"):
        self.s = socket.create_connection(addr, timeout=5)
        self.s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        n = name.encode() + b"\0"
        self.s.sendall(b"YA\xe4\x1e\x00\x00RP" + len(n).to_bytes(4, "little") + n)
        self._read(8)

    def _read(self, n: int) -> bytes:
        b = b""
        while len(b) < n:
            c = self.s.recv(n - len(b))
            if not c:
                raise ConnectionError("closed")
            b += c
        return b

    def _send(self, blocks: list[bytes]) -> None:
        idx = bytes([len(blocks), 1]) + b"\xff" * 8
        sizes = b"".join(len(b).to_bytes(4, "little") for b in blocks) + b"\0\0\0\0"
        self.s.sendall(b"YA\x0a\x00\x00\x00RP" + idx + sizes + b"".join(blocks))

    def _read_value(self, tag: int) -> bytes:
        if tag & 256:
            n = self._read(4)
            out = n
            for _ in range(int.from_bytes(n, "little")):
                t = tag & 255
                if not t:
                    tb = self._read(4)
                    out += tb
                    t = int.from_bytes(tb, "little")
                out += self._read_value(t)
            return out
        size = {1: 4, 9: 4, 10: 8, 17: 8, 32: 1, 64: 2, 128: 4}.get(tag)
        if size:
            return self._read(size)
        n = self._read(4)
        return n + self._read(int.from_bytes(n, "little"))

    def call(self, items: list) -> str:
        self._send([b"\0\0\0\0~d\0\x01", encode_bottle(items)])
        tag = self._read(4)
        body = tag + self._read_value(int.from_bytes(tag, "little"))
        ack = self._read(8)
        self._read(int.from_bytes(ack[2:6], "little"))
        return decode_bottle(Buf(body))

    def close(self) -> None:
        try:
            self._send([b"\x02\0\0\0~\0\0\x01q\0"])
            self._read(8)
        finally:
            self.s.close()


# --------------------------------------------------------------------------- orchestration


class Yarp:
    """A private YARP world: yarpserver on 127.0.0.1:socket, private config dir, children."""

    def __init__(self, yarp_dir: Path, socket_port: int, workdir: Path):
        self.dir = yarp_dir
        self.port = socket_port
        self.work = workdir
        self.conf = workdir / "conf"
        self.conf.mkdir(parents=True, exist_ok=True)
        (self.conf / "yarp.conf").write_text(f"{LOOPBACK} {socket_port} yarp\n")
        self.env = dict(os.environ)
        self.env.update({
            "LD_LIBRARY_PATH": str(yarp_dir / "lib"),
            "YARP_DATA_DIRS": str(yarp_dir / "share" / "yarp"),
            "PATH": f"{yarp_dir / 'bin'}:{os.environ.get('PATH', '')}",
            "YARP_IP": LOOPBACK,
            # YARP 3.5 reads its config dir from YARP_CONFIG_HOME (YARP_CONF is not used).
            "YARP_CONFIG_HOME": str(self.conf),
            "YARP_CONF": str(self.conf),
            "YARP_COLORED_OUTPUT": "0",
        })
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.ns = (LOOPBACK, socket_port)

    def spawn(self, name: str, argv: list[str], env: dict | None = None, stdin=subprocess.DEVNULL):
        log = open(self.work / f"{name}.log", "wb")
        p = subprocess.Popen(argv, env=env or self.env, stdout=log, stderr=subprocess.STDOUT,
                             stdin=stdin, start_new_session=True)
        self.procs.append((name, p))
        return p

    def run(self, argv: list[str], stdin_text: str = "", env: dict | None = None, timeout: float = 20) -> str:
        p = subprocess.run(argv, env=env or self.env, input=stdin_text.encode(), capture_output=True,
                           timeout=timeout)
        return (p.stdout + p.stderr).decode(errors="replace")

    def wait_port(self, name: str, timeout: float = 20) -> tuple[str, int]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                a = ns_query(self.ns, name)
                if a:
                    return a
            except OSError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"{name} did not appear in the name server")

    def start_server(self) -> None:
        # --read: keep 127.0.0.1 from yarp.conf (without it yarpserver replaces a loopback
        # --ip by the first non-loopback interface address and rewrites yarp.conf).
        self.spawn("yarpserver", ["yarpserver", "--read", "--ip", LOOPBACK, "--socket", str(self.port)])
        self.wait_port("/root")

    def stop_proc(self, p: subprocess.Popen, timeout: float = 5) -> None:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
                p.wait(timeout=timeout)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()

    def stop_all(self) -> None:
        for _, p in reversed(self.procs):
            self.stop_proc(p)
        self.procs.clear()


def capture_all(args) -> None:
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="yarp_capture."))
    y = Yarp(Path(args.yarp).expanduser(), args.socket, work)
    notes: list[str] = []   # facts to print at the end (also in work/notes.txt)

    def say(msg: str) -> None:
        print(msg, flush=True)
        notes.append(msg)

    try:
        y.start_server()
        say(f"yarpserver on 127.0.0.1:{args.socket}, work dir {work}")
        y.spawn("right_arm", ["yarpdev", "--device", "controlBoard_nws_yarp", "--subdevice",
                              "fakeMotionControl", "--name", "/icub/right_arm", "--GENERAL::Joints", "16"])
        rpc_addr = y.wait_port("/icub/right_arm/rpc:i")
        y.wait_port("/icub/right_arm/state:o")
        time.sleep(1.0)

        # ---- 1. rpc captures: first the experiments on a fresh board (order matters)
        rpcs = [("rpc_get_cmds.hex", "get icmd cmds"), ("rpc_get_prot.hex", "get prot"),
                ("rpc_get_axes.hex", "get axes"), ("rpc_get_axes_vocab.hex", "[get] [axes]"),
                ("rpc_get_prot_vocab.hex", "[get] [prot]"), ("rpc_get_llim.hex", "get llim 0"),
                ("rpc_get_encs.hex", "get encs"), ("rpc_set_cmod.hex", "set icmd cmod 0 pos")]
        for fname, line in rpcs:
            px = Proxy(rpc_addr, out / fname, f"yarp_capture.py: `echo '{line}' | yarp rpc /proxy`",
                       ns=y.ns, name="/proxy",
                       header=["target is /icub/right_arm/rpc:i of `yarpdev --device controlBoard_nws_yarp "
                               "--subdevice fakeMotionControl --name /icub/right_arm --GENERAL::Joints 16`"])
            px.register()
            px.start()
            reply = y.run(["yarp", "rpc", "/proxy"], stdin_text=line + "\n")
            time.sleep(0.3)
            px.stop()
            say(f"[{fname}] yarp rpc '{line}' printed: {reply.strip()!r}")

        # ---- experiment: position then encoder (not a golden file)
        seq = "set icmd cmod 0 pos\nset pos 0 30\nget enc 0\nget icmd cmds\n"
        say(f"[experiment] yarp rpc session {seq!r} printed: "
            f"{y.run(['yarp', 'rpc', '/icub/right_arm/rpc:i'], stdin_text=seq).strip()!r}")
        time.sleep(0.5)
        enc_lines = "get enc 0\nget encs\n"
        say(f"[experiment] 0.5 s later 'get enc 0' printed: "
            f"{y.run(['yarp', 'rpc', '/icub/right_arm/rpc:i'], stdin_text=enc_lines).strip()!r}")

        # ---- experiment: how long until the encoder follows a position command
        c = RpcClient(rpc_addr)
        say(f"[latency] from-scratch client: set icmd cmod 0 pos -> {c.call(['[set]', '[icmd]', '[cmod]', 0, '[pos]'])}")
        lat = []
        for k in range(10):
            target = 10.0 + k
            t0 = time.monotonic()
            c.call(["[set]", "[pos]", 0, target])
            polls = 0
            while time.monotonic() - t0 < 2:
                polls += 1
                if f" {target!r} " in c.call(["[get]", "[enc]", 0]):
                    break
            lat.append((time.monotonic() - t0, polls))
        c.call(["[set]", "[pos]", 0, 30.0])
        time.sleep(0.1)
        c.close()
        say("[latency] set pos 0 X then poll get enc 0 until X: "
            + ", ".join(f"{t * 1000:.1f} ms/{n} polls" for t, n in lat))

        # ---- 2. state:o stream into a reader
        reader = y.spawn("reader", ["yarp", "read", "/reader", "envelope"])
        reader_addr = y.wait_port("/reader")
        px = Proxy(reader_addr, out / "state_stream.hex",
                   "yarp_capture.py: /icub/right_arm/state:o -> /proxyin (-> `yarp read /reader envelope`)",
                   ns=y.ns, name="/proxyin", gap_ms=args.gap_ms,
                   header=["started by `yarp connect /icub/right_arm/state:o /proxyin`, stopped by "
                           "`yarp disconnect /icub/right_arm/state:o /proxyin` after ~3 messages"])
        px.register()
        px.start()
        say(f"[state_stream.hex] connect: {y.run(['yarp', 'connect', '/icub/right_arm/state:o', '/proxyin']).strip()!r}")
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            conns = px.rec.conns
            if conns and px.rec.data_lines(conns[0], ">") >= 4:  # handshake + 3 messages
                break
            time.sleep(0.002)
        say(f"[state_stream.hex] disconnect: "
            f"{y.run(['yarp', 'disconnect', '/icub/right_arm/state:o', '/proxyin']).strip()!r}")
        time.sleep(0.5)
        px.stop()
        y.stop_proc(reader)
        say("[state_stream.hex] yarp read /reader envelope printed:\n" + (work / "reader.log").read_text().strip())

        # period measurement: 2 s of stream into a reader via a second proxy (not kept)
        reader = y.spawn("reader2", ["yarp", "read", "/reader2", "envelope"])
        px = Proxy(y.wait_port("/reader2"), work / "state_period.hex", "period measurement",
                   ns=y.ns, name="/proxyper", gap_ms=0.5)
        px.register()
        px.start()
        y.run(["yarp", "connect", "/icub/right_arm/state:o", "/proxyper"])
        time.sleep(2.0)
        y.run(["yarp", "disconnect", "/icub/right_arm/state:o", "/proxyper"])
        time.sleep(0.3)
        px.stop()
        y.stop_proc(reader)
        ts = [e[0] for e in px.rec.conns[0]["events"] if e[1] == ">"][2:] if px.rec.conns else []
        if len(ts) > 3:
            d = [b - a for a, b in zip(ts, ts[1:])]
            d.sort()
            say(f"[period] {len(ts)} state:o messages in {ts[-1] - ts[0]:.3f} s: median interval "
                f"{d[len(d) // 2] * 1000:.2f} ms, min {d[0] * 1000:.2f} ms, max {d[-1] * 1000:.2f} ms")
        lines = (work / "reader2.log").read_text().splitlines()
        say("[period] reader2 first lines: " + repr(lines[:3]))

        # ---- 3. yarp write -> proxy -> yarp read (string / list encoding)
        reader = y.spawn("r", ["yarp", "read", "/r"])
        px = Proxy(y.wait_port("/r"), out / "write_strings.hex",
                   "yarp_capture.py: `yarp write /w /proxyw` (proxy -> `yarp read /r`)",
                   ns=y.ns, name="/proxyw",
                   header=["stdin of yarp write: the line: hello \"two words\" 3 4.5 [set] (1 2)"])
        px.register()
        px.start()
        wr = subprocess.Popen(["yarp", "write", "/w", "/proxyw"], env=y.env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
        y.procs.append(("w", wr))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (px.rec.conns and px.rec.data_lines(px.rec.conns[0]) >= 2):
            time.sleep(0.05)
        time.sleep(0.3)
        wr.stdin.write(b'hello "two words" 3 4.5 [set] (1 2)\n')
        wr.stdin.flush()
        time.sleep(0.5)
        wr.stdin.close()
        try:
            wr.wait(timeout=5)
        except subprocess.TimeoutExpired:
            y.stop_proc(wr)
        time.sleep(0.3)
        px.stop()
        y.stop_proc(reader)
        say("[write_strings.hex] yarp read /r printed: " + repr((work / "r.log").read_text().strip()))

        # ---- 5. the standard client (remote_controlboard): open, relayed rpc, position-direct stream.
        # yarpdev always wraps a device; --name makes it wrap remote_controlboard in
        # controlboardwrapper2 (/clientwrap/...), whose command:i turns a yarp-write'd
        # CommandMessage into IPositionDirect::setPositions() calls on the real client, which then
        # streams on /client/command:o -> /proxyarm/command:i -> the fake board.
        cmd_addr = y.wait_port("/icub/right_arm/command:i")
        ext_addr = y.wait_port("/icub/right_arm/stateExt:o")
        dev = ("yarpdev --device remote_controlboard --remote /proxyarm --local /client --carrier tcp"
               " --name /clientwrap")
        # (the wrapper turns [dpos] into 16 setPosition(j) calls, so use [dpo] and [dpog])
        stream_lines = ["([dpo] 0) (12.5)",
                        "([dpog] 16 (" + " ".join(str(j) for j in range(16)) + ")) ("
                        + " ".join(["25.0"] + [f"{j}.0" for j in range(1, 16)]) + ")"]
        pxs = {}
        for suffix, addr, fname, what in [
                ("rpc:i", rpc_addr, "client_rpc.hex",
                 "rpc of the standard client: open, relayed `set icmd cmod 0 posd`, close"),
                ("command:i", cmd_addr, "command_stream.hex",
                 "command:i of the standard client: setPosition(0, 12.5) then setPositions(16, joints 0..15, refs)"),
                ("stateExt:o", ext_addr, "client_stateext.hex",
                 "admin connections of the standard client to the board's stateExt:o (connect/disconnect)")]:
            px = Proxy(addr, out / fname, f"yarp_capture.py: {what}",
                       ns=y.ns, name=f"/proxyarm/{suffix}", gap_ms=args.gap_ms,
                       header=[f"client: `{dev}`",
                               f"/proxyarm/{suffix} forwards to /icub/right_arm/{suffix} of the fake board",
                               "stream: `yarp write /wc /clientwrap/command:i` lines: " + " | ".join(stream_lines)])
            px.register()
            px.start()
            pxs[suffix] = px
        p = y.spawn("client", dev.split())
        y.wait_port("/clientwrap/command:i")
        time.sleep(1.0)
        say("[client_rpc.hex] relayed via yarp rpc /clientwrap/rpc:i: " + repr(y.run(
            ["yarp", "rpc", "/clientwrap/rpc:i"], stdin_text="set icmd cmod 0 posd\n").strip()))
        c = RpcClient(rpc_addr)
        say(f"[command_stream.hex] board cmds now: {c.call(['[get]', '[icmd]', '[cmds]'])}")
        wr = subprocess.Popen(["yarp", "write", "/wc", "/clientwrap/command:i"], env=y.env,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              start_new_session=True)
        y.procs.append(("wc", wr))
        time.sleep(1.0)
        for line in stream_lines:
            wr.stdin.write(line.encode() + b"\n")
            wr.stdin.flush()
            time.sleep(0.3)
            say(f"[command_stream.hex] after {line!r}: board get enc 0 -> {c.call(['[get]', '[enc]', 0])}")
        wr.stdin.close()
        try:
            wr.wait(timeout=5)
        except subprocess.TimeoutExpired:
            y.stop_proc(wr)
        c.call(["[set]", "[icmd]", "[cmod]", 0, "[pos]"])
        c.close()
        time.sleep(0.3)
        y.stop_proc(p)
        time.sleep(0.5)
        for px in pxs.values():
            px.stop()
        say("[client] remote_controlboard log: " + repr([ln for ln in (work / "client.log").read_text()
                                                        .splitlines() if "DEBUG" not in ln][-8:]))

        # ---- 4. name server traffic: companion configured with the proxy as its name server
        with socket.socket() as s:
            s.bind((LOOPBACK, 0))
            ns_proxy_port = s.getsockname()[1]
        nsconf = work / "conf_via_proxy"
        nsconf.mkdir()
        (nsconf / "yarp.conf").write_text(f"{LOOPBACK} {ns_proxy_port} yarp\n")
        env2 = dict(y.env, YARP_CONFIG_HOME=str(nsconf), YARP_CONF=str(nsconf))
        for fname, argv, what in [
            ("name_register.hex", ["yarp", "name", "register", "/foo", "tcp", LOOPBACK, "10123"], None),
            ("name_query.hex", ["yarp", "name", "query", "/foo"], None),
            ("name_port_open.hex", ["yarp", "read", "/x"], "port"),
        ]:
            px = Proxy(y.ns, out / fname, f"yarp_capture.py: `{' '.join(argv)}` with the name server proxied",
                       listen_port=ns_proxy_port,
                       header=[f"the command ran with YARP_CONFIG_HOME=DIR, DIR/yarp.conf = "
                               f"'127.0.0.1 <proxy port> yarp'; real yarpserver at 127.0.0.1:{args.socket}"])
            px.start()
            if what == "port":
                p = y.spawn("x", argv, env=env2)
                time.sleep(2.0)
                y.stop_proc(p)   # SIGINT: yarp read /x unregisters on the way out
                time.sleep(0.5)
                say(f"[{fname}] yarp read /x log: {(work / 'x.log').read_text().strip()!r}")
            else:
                say(f"[{fname}] {' '.join(argv)} printed: {y.run(argv, env=env2).strip()!r}")
            time.sleep(0.3)
            px.stop()
        say("[name] final name list: " + repr(y.run(["yarp", "name", "list"]).strip()))
    finally:
        y.stop_all()
        (work / "notes.txt").write_text("\n".join(notes) + "\n")
        print(f"notes and logs in {work}")
        if args.clean:
            shutil.rmtree(work, ignore_errors=True)


# --------------------------------------------------------------------------- main


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("proxy", help="run one recording proxy")
    p.add_argument("--ns", default=f"{LOOPBACK}:10000", help="name server host:port")
    p.add_argument("--name", help="port name to register for the proxy (omit: no registration)")
    p.add_argument("--target", required=True, help="YARP port name to look up, or host:port")
    p.add_argument("--out", required=True, help=".hex file to write")
    p.add_argument("--listen-port", type=int, default=0, help="proxy listening port (0: any free)")
    p.add_argument("--gap-ms", type=float, default=2.0, help="idle gap that starts a new line")
    p.add_argument("--duration", type=float, default=0, help="stop after S seconds (0: until signal)")
    p.add_argument("--max-conns", type=int, default=0, help="stop after N connections ended")
    p.add_argument("--max-lines", type=int, default=0, help="cut a connection after N lines")
    p.add_argument("--title", default="", help="first comment line of the file")

    p = sub.add_parser("ns", help="send one raw text command to the name server")
    p.add_argument("--ns", default=f"{LOOPBACK}:10000")
    p.add_argument("words", nargs="+", help="e.g. query /foo  |  register /foo tcp 127.0.0.1 1234")

    p = sub.add_parser("dump", help="print .hex files with ASCII")
    p.add_argument("files", nargs="+")

    p = sub.add_parser("decode", help="explain .hex files (YARP tcp carrier + Bottle decoding)")
    p.add_argument("files", nargs="+")

    p = sub.add_parser("all", help="make every golden capture with a private yarpserver")
    p.add_argument("--out", default="yarp/golden")
    p.add_argument("--yarp", default="~/.cache/catchds/yarp", help="YARP install prefix")
    p.add_argument("--socket", type=int, default=10350, help="yarpserver port (private)")
    p.add_argument("--gap-ms", type=float, default=2.0)
    p.add_argument("--clean", action="store_true", help="remove the work dir (logs) at the end")

    args = ap.parse_args()
    if args.cmd == "ns":
        for ln in ns_command(parse_addr(args.ns), "NAME_SERVER " + " ".join(args.words)):
            print(ln)
        return 0
    if args.cmd == "dump":
        for f in args.files:
            dump(Path(f))
        return 0
    if args.cmd == "decode":
        for f in args.files:
            print(f"== {f}")
            decode_file(Path(f))
        return 0
    if args.cmd == "all":
        capture_all(args)
        return 0

    ns = parse_addr(args.ns)
    if args.target.startswith("/"):
        target = ns_query(ns, args.target)
        if not target:
            print(f"{args.target} is not registered", file=sys.stderr)
            return 1
    else:
        target = parse_addr(args.target)
    px = Proxy(target, Path(args.out), args.title or f"yarp_capture.py proxy -> {args.target}",
               gap_ms=args.gap_ms, ns=ns if args.name else None, name=args.name,
               listen_port=args.listen_port, max_lines=args.max_lines)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if args.name:
        px.register()
    px.start()
    print(f"proxy 127.0.0.1:{px.port}{' as ' + args.name if args.name else ''} -> {target[0]}:{target[1]}",
          flush=True)
    t_end = time.monotonic() + args.duration if args.duration else None
    try:
        while not stop.is_set():
            if t_end and time.monotonic() > t_end:
                break
            if args.max_conns and px.done_conns >= args.max_conns:
                break
            stop.wait(0.1)
    finally:
        px.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
