#!/usr/bin/env python3
"""A minimal RTPS capture for debugging discovery and reliability: one line per submessage (time,
interface, UDP addresses, source and INFO_DST GUID prefixes, DATA/HEARTBEAT/ACKNACK/GAP with their
entity ids, sequence numbers, counts and flags; SPDP and SEDP-publication DATA with a few of their
parameters). Needs root (an AF_PACKET socket); run it inside a network namespace to see only that
namespace's traffic.

    python3 scripts/rtps-sniff.py OUT.txt        (stop with SIGINT)
"""
import socket, struct, sys, time, signal
out = open(sys.argv[1], "w")
s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
signal.signal(signal.SIGINT, lambda *a: (out.flush(), sys.exit(0)))
signal.signal(signal.SIGTERM, lambda *a: (out.flush(), sys.exit(0)))
NAMES = {0x15: "DATA", 0x16: "DATA_FRAG", 0x07: "HB", 0x06: "ACKNACK", 0x08: "GAP", 0x0e: "INFO_DST", 0x09: "INFO_TS", 0x12: "NACK_FRAG", 0x13: "HB_FRAG"}
seen = set()
while True:
    pkt, addr = s.recvfrom(70000)
    ifname, proto, pkttype = addr[0], addr[1], addr[2]
    if ifname == "lo" and pkttype == socket.PACKET_OUTGOING:
        continue  # lo: each packet appears twice
    off = 14
    if len(pkt) < off + 28 or pkt[12:14] != b"\x08\x00":
        continue
    ihl = (pkt[off] & 0x0F) * 4
    if pkt[off + 9] != 17:
        continue
    src = socket.inet_ntoa(pkt[off + 12:off + 16]); dst = socket.inet_ntoa(pkt[off + 16:off + 20])
    u = off + ihl
    sport, dport = struct.unpack(">HH", pkt[u:u + 4])
    r = pkt[u + 8:]
    if r[:4] != b"RTPS":
        continue
    prefix = r[8:20].hex()
    t = time.time()
    i = 20
    dst_prefix = ""
    while i + 4 <= len(r):
        sid, flags, ln = r[i], r[i + 1], struct.unpack("<H" if r[i + 1] & 1 else ">H", r[i + 2:i + 4])[0]
        e = "<" if flags & 1 else ">"
        b = r[i + 4:i + 4 + ln]
        name = NAMES.get(sid, hex(sid))
        info = ""
        if sid == 0x0e:
            dst_prefix = b[:12].hex()
        elif sid == 0x07 and len(b) >= 28:
            rd, wr = b[0:4].hex(), b[4:8].hex()
            fh, fl = struct.unpack(e + "iI", b[8:16]); lh, ll = struct.unpack(e + "iI", b[16:24]); cnt = struct.unpack(e + "i", b[24:28])[0]
            info = f"rd={rd} wr={wr} first={(fh<<32)+fl} last={(lh<<32)+ll} count={cnt} final={(flags>>1)&1}"
        elif sid == 0x06 and len(b) >= 20:
            rd, wr = b[0:4].hex(), b[4:8].hex()
            bh, bl = struct.unpack(e + "iI", b[8:16]); nb = struct.unpack(e + "I", b[16:20])[0]
            words = [struct.unpack(e + "I", b[20 + 4 * k:24 + 4 * k])[0] for k in range((nb + 31) // 32)]
            base = (bh << 32) + bl
            req = [base + k for k in range(nb) if words[k // 32] & (1 << (31 - k % 32))]
            cnt = struct.unpack(e + "i", b[20 + 4 * len(words):24 + 4 * len(words)])[0] if len(b) >= 24 + 4 * len(words) else -1
            info = f"rd={rd} wr={wr} base={base} req={req[:8]}{'…' if len(req) > 8 else ''} count={cnt} final={(flags>>1)&1}"
        elif sid in (0x15, 0x16) and len(b) >= 20:
            rd, wr = b[4:8].hex(), b[8:12].hex()
            sh, sl = struct.unpack(e + "iI", b[12:20])
            info = f"rd={rd} wr={wr} sn={(sh<<32)+sl} len={ln}"
            if sid == 0x15 and wr in ("000100c2", "000003c2"):
                # serialized payload: after octetsToInlineQos (b[2:4]) from b[4+?]
                otq = struct.unpack(e + "H", b[2:4])[0]
                q = 4 + otq
                if flags & 0x02:  # inline QoS present: skip PL
                    while q + 4 <= len(b):
                        pid, plen = struct.unpack(e + "HH", b[q:q + 4]); q += 4 + plen
                        if pid == 1: break
                if q + 4 > len(b):
                    out.write(f"{t:.6f} {ifname} {src}:{sport}->{dst}:{dport} from={prefix} to={dst_prefix} {name} {info} short\n")
                    i += 4 + ln
                    continue
                pl = b[q + 4:]
                pe = "<" if b[q + 1] in (1, 3) else ">"
                pids = {}
                k = 0
                while k + 4 <= len(pl):
                    pid, plen = struct.unpack(pe + "HH", pl[k:k + 4])
                    if pid == 1: break
                    pids.setdefault(pid, []).append(pl[k + 4:k + 4 + plen].hex())
                    k += 4 + plen
                if wr == "000100c2":
                    info += " bes=" + ",".join(pids.get(0x58, [])) + " guid=" + ",".join(pids.get(0x50, [])) + " lease=" + ",".join(pids.get(0x02, []))
                else:
                    info += " ep=" + ",".join(pids.get(0x5a, [])) + " topic=" + bytes.fromhex(pids.get(0x05, ["00000000"])[0][8:]).split(b"\0")[0].decode(errors="replace")
        elif sid == 0x08 and len(b) >= 16:
            rd, wr = b[0:4].hex(), b[4:8].hex()
            sh, sl = struct.unpack(e + "iI", b[8:16])
            info = f"rd={rd} wr={wr} start={(sh<<32)+sl}"
        if sid not in (0x09, 0x0e):
            out.write(f"{t:.6f} {ifname} {src}:{sport}->{dst}:{dport} from={prefix} to={dst_prefix} {name} {info}\n")
        if ln == 0 and sid not in (0x15, 0x16):
            break
        i += 4 + ln
