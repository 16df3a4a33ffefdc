"""Reading YARP 3 wire captures (yarp/golden/*.hex, format in yarp/golden/README.md):
the .hex files, a hex + ASCII dump, and a decoder of the tcp carrier, the port command and
Bottle contents; and encoding a Bottle of ints, floats and strings (for `RpcClient`).

Stdlib only. Used by scripts/yarp_capture.py (`dump`, `decode`, the rpc client).
"""

from __future__ import annotations

import struct
from pathlib import Path


# --------------------------------------------------------------------------- hex dump


def read_hex(path: Path) -> list[tuple[str, bytes, str]]:
    """Return [(direction, bytes, last_comment)] from a .hex file."""
    out, comment = [], ""
    for ln in path.read_text().splitlines():
        if ln.startswith("#"):
            comment = ln
            continue
        if ln[:1] in "<>":
            out.append((ln[0], bytes.fromhex(ln[1:]), comment))
    return out


def dump(path: Path) -> None:
    for ln in path.read_text().splitlines():
        if ln.startswith("#") or not ln.strip():
            print(ln)
            continue
        d, data = ln[0], bytes.fromhex(ln[1:])
        for i in range(0, len(data), 16):
            chunk = data[i:i + 16]
            hx = " ".join(f"{b:02x}" for b in chunk)
            asc = "".join(chr(b) if 32 <= b < 127 else "." for b in chunk)
            print(f"{d if i == 0 else ' '} {i:04x}  {hx:<47}  {asc}")



# --------------------------------------------------------------------------- decoding

TAGS = {32: "int8", 64: "int16", 1: "int32", 17: "int64", 9: "vocab32", 128: "float32",
        10: "float64", 4: "string", 12: "blob", 256: "list", 512: "dict"}


class Buf:
    def __init__(self, data: bytes):
        self.d, self.i = data, 0

    def take(self, n: int) -> bytes:
        if self.i + n > len(self.d):
            raise ValueError(f"short read: want {n} at {self.i}, have {len(self.d) - self.i}")
        b = self.d[self.i:self.i + n]
        self.i += n
        return b

    def i32(self) -> int:
        return int.from_bytes(self.take(4), "little", signed=True)

    def left(self) -> int:
        return len(self.d) - self.i


def vocab_str(v: int) -> str:
    return "[" + v.to_bytes(4, "little").rstrip(b"\0").decode("latin-1") + "]"


def decode_value(b: Buf, tag: int) -> str:
    import struct
    if tag & 256:  # list: inner tag (0 = every element tagged), count
        sub = tag & 255
        n = b.i32()
        items = [decode_value(b, sub if sub else b.i32()) for _ in range(n)]
        return "(" + " ".join(items) + ")"
    if tag == 1:
        return str(b.i32())
    if tag == 17:
        return str(int.from_bytes(b.take(8), "little", signed=True)) + "L"
    if tag == 32:
        return str(int.from_bytes(b.take(1), "little", signed=True)) + "i8"
    if tag == 64:
        return str(int.from_bytes(b.take(2), "little", signed=True)) + "i16"
    if tag == 9:
        return vocab_str(b.i32())
    if tag == 10:
        return repr(struct.unpack("<d", b.take(8))[0])
    if tag == 128:
        return repr(struct.unpack("<f", b.take(4))[0]) + "f"
    if tag == 4:
        n = b.i32()
        return '"' + b.take(n).decode("latin-1").replace("\0", "\\0") + f'"/{n}'
    if tag == 12:
        n = b.i32()
        return "{blob " + b.take(n).hex(" ") + "}"
    raise ValueError(f"unknown tag {tag:#x}")


def decode_bottle(b: Buf) -> str:
    """A top-level Bottle on the wire: tag (list|sub) + count + elements."""
    tag = b.i32()
    if not tag & 256:
        raise ValueError(f"not a list tag {tag:#x}")
    return f"tag={tag:#x} " + decode_value(b, tag)


def hx(b: bytes) -> str:
    return b.hex(" ")


def decode_connection(lines: list[tuple[str, bytes]]) -> list[str]:
    """Explain one YARP tcp-carrier (or name-server text) connection."""
    cli = b"".join(d for s, d in lines if s == ">")
    if cli[:2] != b"YA":
        return [f"text {s} {d.decode('latin-1')!r}" for s, d in lines]
    out = []
    # group consecutive same-direction lines into turns
    turns: list[tuple[str, bytes]] = []
    for s, d in lines:
        if turns and turns[-1][0] == s:
            turns[-1] = (s, turns[-1][1] + d)
        else:
            turns.append((s, d))
    expect_reply = []  # per client message: True if the server sends a reply before the ack
    first_client, first_server = True, True
    for s, data in turns:
        b = Buf(data)
        try:
            if s == ">":
                if first_client:
                    first_client = False
                    h = b.take(8)
                    n = b.i32()
                    name = b.take(n)
                    out.append(f"> header {hx(h)} ({'acks' if h[2] & 0x80 else 'no acks'}); "
                               f"sender name len={n} {name!r}")
                while b.left():
                    h = b.take(8)
                    ilen = int.from_bytes(h[2:6], "little")
                    idx = b.take(ilen)
                    nblk, nrep = idx[0], idx[1]
                    sizes = [b.i32() for _ in range(nblk)]
                    rsizes = [b.i32() for _ in range(nrep)]
                    payload = b"".join(b.take(n) for n in sizes)
                    p = Buf(payload)
                    pc = p.take(8)
                    ch = chr(pc[5]) if pc[5] else "\\0"
                    txt = ""
                    if pc[5] == 0:
                        slen = int.from_bytes(pc[:4], "little")
                        txt = p.take(slen).decode("latin-1")
                        ch0 = txt[:1]
                    else:
                        ch0 = chr(pc[5])
                    rest = ""
                    if ch0 in "dD" and p.left():
                        rest = decode_bottle(p)
                    elif p.left():
                        rest = "raw " + hx(p.take(p.left()))
                    expect_reply.append(ch0 in "da" or (ch0 == "\\0"))
                    out.append(f"> message: {hx(h)} index {hx(idx)} blocks={sizes} reply_sizes={rsizes}")
                    out.append(f"    port command {hx(pc)} ch={ch!r}" + (f" text={txt!r}" if txt else "")
                               + (f" -> {rest}" if rest else ""))
            else:
                if first_server:
                    first_server = False
                    h = b.take(8)
                    out.append(f"< header reply {hx(h)} (port field {int.from_bytes(h[2:4], 'little')})")
                while b.left():
                    if b.d[b.i:b.i + 2] == b"YA" and b.d[b.i + 6:b.i + 8] == b"RP":
                        h = b.take(8)
                        n = int.from_bytes(h[2:6], "little")
                        extra = b.take(n)
                        out.append(f"< ack {hx(h)}" + (f" + {hx(extra)}" if n else ""))
                    else:
                        start = b.i
                        val = decode_bottle(b)
                        out.append(f"< raw reply ({b.i - start} bytes, no index/header): {val}")
        except ValueError as e:
            out.append(f"{s} undecoded ({e}): {hx(data[b.i:])}")
    return out


def decode_file(path: Path) -> None:
    conns: list[tuple[str, list[tuple[str, bytes]]]] = []
    for ln in path.read_text().splitlines():
        if ln.startswith("# connection"):
            conns.append((ln, []))
        elif ln[:1] in "<>":
            conns[-1][1].append((ln[0], bytes.fromhex(ln[1:])))
    for title, c in conns:
        print(title)
        for ln in decode_connection(c):
            print("  " + ln)


# --------------------------------------------------------------------------- minimal client


def encode_bottle(items: list) -> bytes:
    """Mixed-list Bottle (tag 0x100): '[abc]' -> vocab32, int -> int32, float -> float64,
    str -> string (no NUL), list -> nested mixed list."""
    import struct
    out = [struct.pack("<ii", 256, len(items))]
    for v in items:
        if isinstance(v, list):
            out.append(encode_bottle(v))
        elif isinstance(v, bool) or isinstance(v, int):
            out.append(struct.pack("<ii", 1, v))
        elif isinstance(v, float):
            out.append(struct.pack("<id", 10, v))
        elif isinstance(v, str) and v.startswith("[") and v.endswith("]"):
            out.append(struct.pack("<i", 9) + v[1:-1].encode().ljust(4, b"\0"))
        else:
            b = v.encode()
            out.append(struct.pack("<ii", 4, len(b)) + b)
    return b"".join(out)
