#!/usr/bin/env python3
"""python-canopen (an independent CANopen stack) as the master of the emulated CiA 402 drives.

    master_vs_drives.py IFACE NODE_A,NODE_B

The drives (tests/devices, `emulated-drives --can IFACE --nodes A,B`) must be running on the
SocketCAN interface IFACE. Every check is made on what this stack sees: python-canopen's SDO
client (aborts, timeouts), its heartbeat consumer (NMT states), its EMCY consumer and PDO
decoding, and every frame python-can received. Prints one `check: NAME: ok` line per check and
exits 1 at the first failure with the reason; the test that runs it (tests/devices/tests/
canopen_peer.rs) reads the `candump -L` recording made meanwhile.

Each wait has a hang guard (AGV_HIL_WAIT_S, default 20 s); no check asserts how fast the
drives answer, only what they answer and in which order.
"""

import os
import struct
import sys
import threading
import time

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

MASTER = 0x7F
# The drives' consumer time for the master's heartbeat, and the master's period: a wide
# margin, since this master is Python threads on the HIL VM's emulated CPU.
CONSUMER_MS = 1500
MASTER_PERIOD_S = 0.1
EDS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "emulated_drive.eds")
WAIT_S = float(os.environ.get("AGV_HIL_WAIT_S", "20"))
BAD_COMMAND = 0x05040001


class Failed(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failed(what)


def ok(name):
    print(f"check: {name}: ok", flush=True)


class Recorder(can.Listener):
    """Every frame python-can received, with its kernel timestamp."""

    def __init__(self):
        self.frames = []
        self.cond = threading.Condition()

    def on_message_received(self, msg):
        if msg.is_error_frame or msg.is_extended_id:
            return
        with self.cond:
            self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))
            self.cond.notify_all()

    def mark(self):
        with self.cond:
            return len(self.frames)

    def since(self, start):
        with self.cond:
            return list(self.frames[start:])

    def wait(self, start, pred, what, timeout=None):
        """The first frame at or after index `start` that `pred(ts, id, data)` accepts."""
        end = time.monotonic() + (timeout if timeout is not None else WAIT_S)
        i = start
        with self.cond:
            while True:
                while i < len(self.frames):
                    f = self.frames[i]
                    i += 1
                    if pred(*f):
                        return f
                left = end - time.monotonic()
                if left <= 0:
                    raise Failed(f"timed out waiting for {what}")
                self.cond.wait(left)


def emcy_of(node, code):
    return lambda ts, cid, d: cid == 0x80 + node and len(d) == 8 and struct.unpack_from("<H", d)[0] == code


def statusword(d):
    return struct.unpack_from("<H", d)[0]


def tpdo1_state(node, mask, value):
    return lambda ts, cid, d: cid == 0x180 + node and len(d) >= 2 and statusword(d) & mask == value


def tpdo2_velocity(node, pred):
    return lambda ts, cid, d: cid == 0x280 + node and len(d) >= 4 and pred(struct.unpack_from("<i", d)[0])


def heartbeat_state(node, want):
    """Waits for a heartbeat of `node` reporting `want` (one sent before the NMT command may
    still be on its way) and returns the state python-canopen decoded."""
    end = time.monotonic() + WAIT_S
    while True:
        state = node.nmt.wait_for_heartbeat(WAIT_S)
        if state == want or time.monotonic() > end:
            return state


def expect_abort(fn, code, what):
    try:
        fn()
    except SdoAbortedError as e:
        check(e.code == code, f"{what}: abort 0x{e.code:08X}, want 0x{code:08X}")
        return
    except SdoCommunicationError as e:
        raise Failed(f"{what}: no answer ({e}), want abort 0x{code:08X}")
    raise Failed(f"{what}: accepted, want abort 0x{code:08X}")


def expect_silence(fn, what):
    try:
        fn()
    except SdoCommunicationError:
        return
    except SdoAbortedError as e:
        raise Failed(f"{what}: abort 0x{e.code:08X}, want no answer")
    raise Failed(f"{what}: answered, want no answer")


class Periodic:
    """A frame sent every `period` s from a thread (python-can's socketcan send_periodic needs
    the kernel's CAN_BCM, which the HIL VM's kernel may lack)."""

    def __init__(self, net, can_id, data, period):
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(net, can_id, bytes(data), period), daemon=True)
        self.thread.start()

    def _run(self, net, can_id, data, period):
        next_t = time.monotonic()
        while not self.stopped.is_set():
            net.send_message(can_id, data)
            next_t += period
            self.stopped.wait(max(0.0, next_t - time.monotonic()))

    def stop(self):
        self.stopped.set()
        self.thread.join()


def rpdo(net, node, cw, v=0):
    net.send_message(0x200 + node, struct.pack("<Hi", cw, v))


def main():
    iface = sys.argv[1]
    ids = [int(x) for x in sys.argv[2].split(",")]
    check(len(ids) == 2, "two node ids expected")
    a, b = ids
    rec = Recorder()
    net = canopen.Network()
    net.listeners.append(rec)
    net.connect(interface="socketcan", channel=iface)
    nodes = {}
    for n in ids:
        node = canopen.RemoteNode(n, EDS)
        node.sdo.RESPONSE_TIMEOUT = 2.0
        net.add_node(node)
        nodes[n] = node
    try:
        run(net, rec, nodes, a, b)
    finally:
        net.sync.stop()
        net.disconnect()


def run(net, rec, nodes, a, b):
    od = canopen.import_od(EDS)

    # --- NMT reset node: boot-up, pre-operational --------------------------------------
    for n, node in nodes.items():
        start = rec.mark()
        node.nmt.send_command(0x81)
        rec.wait(start, lambda ts, cid, d, n=n: cid == 0x700 + n and d == b"\x00", f"boot-up of node {n}")
    ok("NMT reset node: boot-up of both drives")

    # --- Object dictionary, 0x1018 identity -----------------------------------------------
    serials = []
    for n, node in nodes.items():
        check(node.sdo[0x1000].raw == 0x00020192, f"node {n}: device type")
        check(node.sdo[0x1018][0].raw == 4, f"node {n}: 0x1018:0")
        for sub in (1, 2, 3):
            got, want = node.sdo[0x1018][sub].raw, od[0x1018][sub].default
            check(got == want, f"node {n}: 0x1018:{sub} = 0x{got:08X}, want 0x{want:08X}")
        serials.append(node.sdo[0x1018][4].raw)
        check(node.sdo[0x1001].raw == 0, f"node {n}: error register")
        check(node.sdo[0x6007].raw == 1, f"node {n}: 0x6007 default (fault)")
        check(node.sdo[0x1016][0].raw == 4, f"node {n}: 0x1016:0")
        for index in (0x6083, 0x6084, 0x6085, 0x605A):
            got, want = node.sdo[index].raw, od[index].default
            check(got == want, f"node {n}: 0x{index:04X} = {got}, want the EDS default {want}")
    check(all(serials) and serials[0] != serials[1], f"serial numbers {serials}")
    ok(f"0x1018 identity: vendor 0x{od[0x1018][1].default:08X}, serials {[hex(s) for s in serials]}")

    # --- Heartbeat producer: pre-operational --------------------------------------------------
    for n, node in nodes.items():
        node.sdo["Producer heartbeat time"].raw = 100
        check(heartbeat_state(node, "PRE-OPERATIONAL") == "PRE-OPERATIONAL", f"node {n}: heartbeat state")
    ok("heartbeat: PRE-OPERATIONAL")

    # --- SDO abort codes --------------------------------------------------------------------
    for n, node in nodes.items():
        sdo = node.sdo
        expect_abort(lambda: sdo.upload(0x2345, 0), 0x06020000, f"node {n}: missing object")
        expect_abort(lambda: sdo.upload(0x6041, 7), 0x06090011, f"node {n}: missing sub-index")
        expect_abort(lambda: sdo.download(0x6041, 0, b"\x01\x00"), 0x06010002, f"node {n}: read-only")
        expect_abort(lambda: sdo.download(0x1018, 1, b"\x01\x00\x00\x00"), 0x06010002, f"node {n}: 0x1018 read-only")
        expect_abort(lambda: sdo.download(0x6060, 0, b"\x03\x00\x00\x00"), 0x06070010, f"node {n}: length")
        expect_abort(lambda: sdo.download(0x6060, 0, b"\x07"), 0x06090030, f"node {n}: mode 7")
        expect_abort(lambda: sdo.download(0x1800, 2, b"\xf1"), 0x06090030, f"node {n}: transmission type 241")
        expect_abort(lambda: sdo.download(0x6007, 0, b"\x04\x00"), 0x06090030, f"node {n}: 0x6007 = 4")
        expect_abort(lambda: sdo.download(0x6084, 0, b"\x00\x00\x00\x00"), 0x06090030, f"node {n}: 0x6084 = 0")
        expect_abort(lambda: sdo.download(0x605A, 0, b"\x03\x00"), 0x06090030, f"node {n}: 0x605A = 3 (current limit)")
        expect_abort(lambda: sdo.download(0x1A00, 0, b"\x00"), 0x06010000, f"node {n}: mapping an enabled PDO")
        entry = struct.pack("<I", (MASTER << 16) | 500)
        sdo.download(0x1016, 1, entry)
        expect_abort(lambda: sdo.download(0x1016, 2, entry), 0x06040043, f"node {n}: second 0x1016 entry for the same node")
        sdo.download(0x1016, 1, b"\x00\x00\x00\x00")
        expect_abort(
            lambda: sdo.download(0x60FF, 0, b"\x00\x00\x00\x00", force_segment=True),
            BAD_COMMAND,
            f"node {n}: segmented download",
        )
        expect_abort(lambda: sdo.open(0x1018, 1, "rb", block_transfer=True), BAD_COMMAND, f"node {n}: block upload")
        expect_abort(
            lambda: sdo.open(0x1017, 0, "wb", size=2, block_transfer=True), BAD_COMMAND, f"node {n}: block download"
        )
        for raw, what in (
            (bytes.fromhex("21FF600004000000"), "segmented download initiate 601#21FF600004000000"),
            (bytes.fromhex("A418100100000000"), "block upload initiate 0xA4"),
            (bytes.fromhex("E000100000000000"), "invalid command specifier 0xE0"),
            (bytes.fromhex("6000000000000000"), "upload segment without a transfer"),
            (bytes.fromhex("0001020304050607"), "download segment without a transfer"),
        ):
            expect_abort(lambda: sdo.request_response(raw), BAD_COMMAND, f"node {n}: {what}")
    ok("SDO aborts: 0x06020000 0x06090011 0x06010002 0x06070010 0x06090030 0x06010000 0x06040043, 0x05040001 for segmented/block/invalid")

    # --- CiA 402 transitions (by SDO) ---------------------------------------------------------
    for n, node in nodes.items():
        node.sdo[0x6060].raw = 3
        check(node.sdo[0x6061].raw == 3, f"node {n}: mode display")
        steps = [
            (None, 0x4F, 0x40, "switch on disabled"),
            (0x06, 0x6F, 0x21, "ready to switch on"),
            (0x07, 0x6F, 0x23, "switched on"),
            (0x0F, 0x6F, 0x27, "operation enabled"),
            (0x02, 0x6F, 0x07, "quick stop active"),
            (0x0F, 0x6F, 0x27, "operation enabled (from quick stop)"),
            (0x07, 0x6F, 0x23, "switched on (disable operation)"),
            (0x06, 0x6F, 0x21, "ready to switch on (shutdown)"),
            (0x00, 0x4F, 0x40, "switch on disabled (disable voltage)"),
        ]
        for cw, mask, want, what in steps:
            if cw is not None:
                node.sdo[0x6040].raw = cw
            sw = node.sdo[0x6041].raw
            check(sw & mask == want, f"node {n}: {what}: statusword 0x{sw:04X}")
    ok("CiA 402 transitions 2, 3, 4, 11, 16, 5, 8, 7 and their statuswords")

    # --- NMT: operational, stopped (no SDO, no PDO), pre-operational ----------------------------
    for n, node in nodes.items():
        node.nmt.state = "OPERATIONAL"
        check(heartbeat_state(node, "OPERATIONAL") == "OPERATIONAL", f"node {n}: heartbeat operational")
    start = rec.mark()
    net.sync.transmit()
    for n in nodes:
        rec.wait(start, lambda ts, cid, d, n=n: cid == 0x180 + n, f"TPDO1 of node {n} on SYNC")
    for n, node in nodes.items():
        node.nmt.state = "STOPPED"
        check(heartbeat_state(node, "STOPPED") == "STOPPED", f"node {n}: heartbeat stopped")
    start = rec.mark()
    for n, node in nodes.items():
        expect_silence(lambda: node.sdo.upload(0x1000, 0), f"node {n}: SDO upload in Stopped")
        expect_silence(lambda: node.sdo.request_response(bytes.fromhex("E000100000000000")), f"node {n}: 0xE0 in Stopped")
    net.sync.transmit()
    time.sleep(0.5)
    sent = [f for f in rec.since(start) if f[1] != 0x700 + a and f[1] != 0x700 + b]
    check(not sent, f"frames other than heartbeats in Stopped: {sent}")
    for n, node in nodes.items():
        node.nmt.state = "PRE-OPERATIONAL"
        check(heartbeat_state(node, "PRE-OPERATIONAL") == "PRE-OPERATIONAL", f"node {n}: heartbeat pre-operational")
        check(node.sdo[0x1000].raw == 0x00020192, f"node {n}: SDO after Stopped")
    ok("NMT: OPERATIONAL (PDOs), STOPPED (no SDO answer, no PDO, heartbeat 04), PRE-OPERATIONAL (SDO again)")

    # --- TPDO transmission types 1..240: every n-th SYNC ----------------------------------------
    tp = nodes[a].tpdo
    tp.read()
    for n_sync in (1, 2, 7, 240):
        nodes[a].nmt.state = "PRE-OPERATIONAL"
        tp[1].trans_type = n_sync
        tp[1].enabled = True
        tp[1].save()
        check(nodes[a].sdo[0x1800][2].raw == n_sync, f"type {n_sync} written")
        nodes[a].nmt.state = "OPERATIONAL"
        heartbeat_state(nodes[a], "OPERATIONAL")
        syncs = 3 * n_sync if n_sync < 240 else 2 * n_sync
        answered = []
        for k in range(1, syncs + 1):
            start = rec.mark()
            net.sync.transmit()
            if k % n_sync == 0:
                rec.wait(start, lambda ts, cid, d: cid == 0x180 + a, f"type {n_sync}: TPDO1 after SYNC {k}")
            else:
                time.sleep(0.01)
            if any(f[1] == 0x180 + a for f in rec.since(start)):
                answered.append(k)
        want = list(range(n_sync, syncs + 1, n_sync))
        check(answered == want, f"type {n_sync}: TPDO1 after SYNCs {answered}, want {want}")
    ok("TPDO types 1, 2, 7, 240: one TPDO on every n-th SYNC")

    # --- TPDO types 254 / 255: on change (inhibit time) and on the event timer ------------------
    for n, tt in ((a, 254), (b, 255)):
        node = nodes[n]
        node.nmt.state = "PRE-OPERATIONAL"
        node.tpdo.read()
        node.tpdo[1].trans_type = tt
        node.tpdo[1].inhibit_time = 100  # 10 ms
        node.tpdo[1].event_timer = 100  # ms
        node.tpdo[1].enabled = True
        node.tpdo[1].save()
        node.sdo[0x6060].raw = 3
        node.nmt.state = "OPERATIONAL"
        for cw in (0x06, 0x07, 0x0F):
            rpdo(net, n, cw)
            time.sleep(0.02)
    start = rec.mark()
    time.sleep(1.0)  # no SYNC, nothing changes: the event timer alone
    at_rest = rec.since(start)
    for n, tt in ((a, 254), (b, 255)):
        ts = [f[0] for f in at_rest if f[1] == 0x180 + n]
        # The event timer (100 ms) sends them, at most 11 in 1 s (a late one only lowers it).
        check(3 <= len(ts) <= 11, f"type {tt}: {len(ts)} TPDO1 at rest in 1 s")
        sw = statusword([f for f in at_rest if f[1] == 0x180 + n][-1][2])
        check(sw & 0x6F == 0x27, f"type {tt}: statusword 0x{sw:04X}")
    start = rec.mark()
    tasks = [Periodic(net, 0x200 + n, struct.pack("<Hi", 0x0F, 10000), 0.01) for n in (a, b)]
    time.sleep(0.5)
    for t in tasks:
        t.stop()
    moving = rec.since(start)
    for n, tt in ((a, 254), (b, 255)):
        # The position changes all the time: sent on change, more often than the event
        # timer would (6 in 0.5 s), at most once per inhibit time (52 in 0.5 s).
        count = sum(1 for f in moving if f[1] == 0x180 + n)
        check(6 < count <= 52, f"type {tt}: {count} TPDO1 in 0.5 s moving (inhibit 10 ms)")
    start = rec.mark()
    for n in (a, b):
        rpdo(net, n, 0x010F)  # halt: target reached
    for n, tt in ((a, 254), (b, 255)):
        rec.wait(start, tpdo1_state(n, 0x0400, 0x0400), f"type {tt}: TPDO1 with the halted statusword")
    ok("TPDO types 254 and 255: on change within the inhibit time, event timer at rest, no SYNC needed")

    # --- EMCY 0x8210 on a short RPDO, 0x8220 on a long one -----------------------------------
    start = rec.mark()
    nodes[a].emcy.reset()
    net.send_message(0x200 + a, b"\x0f\x00\x00\x00")
    f = rec.wait(start, emcy_of(a, 0x8210), "EMCY 0x8210 for a 4-byte RPDO")
    net.send_message(0x200 + a, b"\x0f\x00\x00\x00\x00\x00\x00\x00")
    rec.wait(start, emcy_of(a, 0x8220), "EMCY 0x8220 for an 8-byte RPDO")
    time.sleep(0.1)
    codes = [e.code for e in nodes[a].emcy.log]
    check(0x8210 in codes and 0x8220 in codes, f"python-canopen EMCY log {codes}")
    ok("EMCY 0x8210 for an RPDO shorter than its mapping (0x8220 longer)")

    # --- Consumer heartbeat of the master: loss -> 0x6007 reaction, EMCY 0x8130, recovery ---------
    for n, node in nodes.items():
        node.nmt.state = "PRE-OPERATIONAL"
        node.tpdo.read()
        for p in (1, 2):
            node.tpdo[p].trans_type = 255
            node.tpdo[p].inhibit_time = 50  # 5 ms
            node.tpdo[p].event_timer = 50
            node.tpdo[p].enabled = True
            node.tpdo[p].save()
        node.sdo[0x6085].raw = 100000
    nodes[a].sdo[0x6007].raw = 3  # quick stop; node b keeps the default 1 (fault)
    nodes[a].sdo[0x6083].raw = 100000  # profile acceleration: 20000 in 0.2 s
    hb = Periodic(net, 0x700 + MASTER, b"\x05", MASTER_PERIOD_S)
    sync = Periodic(net, 0x80, b"", 0.02)
    for node in nodes.values():
        node.nmt.state = "OPERATIONAL"
    for n in (a, b):
        for cw in (0x00, 0x06, 0x07, 0x0F):
            rpdo(net, n, cw)
            time.sleep(0.02)
    start = rec.mark()
    tasks = {n: Periodic(net, 0x200 + n, struct.pack("<Hi", 0x0F, 20000), 0.02) for n in (a, b)}
    for n in (a, b):
        rec.wait(start, tpdo2_velocity(n, lambda v: v == 20000), f"node {n} at 20000")
    up = [struct.unpack_from("<i", f[2])[0] for f in rec.since(start) if f[1] == 0x280 + a]
    up = up[: up.index(20000) + 1] if 20000 in up else up
    check(sum(1 for v in up if 0 < v < 20000) >= 3 and all(x <= y for x, y in zip(up, up[1:])),
          f"node {a}: a ramp up at 0x6083, not a step: {up}")
    ok(f"profile acceleration 0x6083: node {a} ramps to 20000 through {sum(1 for v in up if 0 < v < 20000)} TPDO values")
    # Only now the consumer heartbeat (a Python master on the VM's emulated CPU may stall
    # for a while during the set-up): watching starts at the master's next heartbeat.
    for node in nodes.values():
        node.sdo[0x1016][1].raw = (MASTER << 16) | CONSUMER_MS
    time.sleep(2 * MASTER_PERIOD_S)
    start = rec.mark()
    # The master's heartbeat and its RPDOs stop; SYNC goes on (without SYNC as well, the
    # drives' own command timeout of 0.1 s would zero the wheels long before the consumer
    # time, and no quick stop ramp would be left to see).
    hb.stop()
    for t in tasks.values():
        t.stop()
    silent_at = time.time()
    e_a = rec.wait(start, emcy_of(a, 0x8130), "EMCY 0x8130 from the quick-stop drive")
    e_b = rec.wait(start, emcy_of(b, 0x8130), "EMCY 0x8130 from the faulting drive")
    check(e_a[2][2] == 0x11 and e_b[2][2] & 0x11 == 0x11, f"error registers {e_a[2][2]:#x} {e_b[2][2]:#x}")
    q = rec.wait(start, tpdo1_state(a, 0x6F, 0x07), "quick stop active")
    zero = tpdo2_velocity(a, lambda v: v == 0)
    rest = rec.wait(start, lambda ts, cid, d: ts >= q[0] and zero(ts, cid, d), "the quick-stop wheel at rest")
    ramp = [struct.unpack_from("<i", f[2])[0] for f in rec.since(start) if f[1] == 0x280 + a and q[0] <= f[0] <= rest[0]]
    seen = [(round(f[0] - silent_at, 4), hex(f[1]), f[2].hex()) for f in rec.since(start) if f[1] in (0x180 + a, 0x280 + a, 0x80 + a)]
    check(sum(1 for v in ramp if 0 < v < 20000) >= 3, f"a ramp, not a step: {ramp}; node {a} sent {seen}")
    check(all(x >= y for x, y in zip(ramp, ramp[1:])), f"the ramp only decreases: {ramp}")
    rec.wait(start, tpdo1_state(b, 0x4F, 0x08), "fault of node b")
    check(nodes[a].sdo[0x1001].raw == 0x11, "node a: error register 0x11")
    check(nodes[b].sdo[0x6041].raw & 0x4F == 0x08, "node b: fault")
    print(
        f"measure: python: master silent at {silent_at:.6f}; node {a} EMCY 0x8130 +{e_a[0] - silent_at:.3f} s, "
        f"quick stop +{q[0] - silent_at:.3f} s, at rest +{rest[0] - silent_at:.3f} s; node {b} EMCY +{e_b[0] - silent_at:.3f} s",
        flush=True,
    )
    ok("master heartbeat lost: EMCY 0x8130 (register 0x11), 0x6007=3 quick stop on the 0x6085 ramp, 0x6007=1 fault")

    start = rec.mark()
    hb = Periodic(net, 0x700 + MASTER, b"\x05", MASTER_PERIOD_S)
    rec.wait(start, emcy_of(a, 0x0000), "EMCY error reset from node a when the master beats again")
    for node in nodes.values():
        node.sdo[0x1016][1].raw = 0  # the master reconfigures them (no watch during the rest)
    rpdo(net, b, 0x80)
    rec.wait(start, emcy_of(b, 0x0000), "EMCY error reset from node b after the fault reset")
    for cw in (0x06, 0x07, 0x0F):
        rpdo(net, b, cw)
        time.sleep(0.02)
    start = rec.mark()
    tasks = {n: Periodic(net, 0x200 + n, struct.pack("<Hi", 0x0F, 20000), 0.02) for n in (a, b)}
    for n in (a, b):
        rec.wait(start, tpdo1_state(n, 0x6F, 0x27), f"node {n} operation enabled again")
        rec.wait(start, tpdo2_velocity(n, lambda v: v == 20000), f"node {n} at 20000 again")
    check(nodes[a].sdo[0x1001].raw == 0 and nodes[b].sdo[0x1001].raw == 0, "error registers clear")
    ok("recovery: heartbeat again (EMCY 0000), fault reset and enable: both running")

    # --- RPDO deadline 0x1400:5 ----------------------------------------------------------------
    nodes[a].sdo[0x1400][5].raw = 1000
    time.sleep(0.3)
    start = rec.mark()
    tasks[a].stop()  # SYNC and heartbeat go on
    rec.wait(start, emcy_of(a, 0x8250), "EMCY 0x8250 (RPDO timeout)")
    rec.wait(start, tpdo1_state(a, 0x6F, 0x07), "quick stop on the RPDO timeout")
    start = rec.mark()
    tasks[a] = Periodic(net, 0x200 + a, struct.pack("<Hi", 0x0F, 20000), 0.02)
    rec.wait(start, emcy_of(a, 0x0000), "EMCY error reset when the RPDOs come back")
    rec.wait(start, tpdo1_state(a, 0x6F, 0x27), "operation enabled after the RPDO timeout")
    ok("RPDO event timer 0x1400:5: EMCY 0x8250, quick stop, back with the next RPDOs")

    for t in tasks.values():
        t.stop()
    hb.stop()
    sync.stop()
    for node in nodes.values():
        node.nmt.send_command(0x81)
    print("master_vs_drives: all checks passed", flush=True)


if __name__ == "__main__":
    try:
        main()
    except Failed as e:
        print(f"FAILED: {e}", flush=True)
        sys.exit(1)
