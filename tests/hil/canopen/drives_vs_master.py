#!/usr/bin/env python3
"""python-canopen (an independent CANopen stack) as two CiA 402 drives against can-driver.

    drives_vs_master.py IFACE

Nodes 1 and 2 are python-canopen `LocalNode`s built from emulated_drive.eds: boot-up, NMT
slave and heartbeat producer per 0x1017 (python-canopen's NmtSlave), SDO server (python-
canopen's SdoServer, with this script's checks of PDO mapping writes), and, written here on
python-can frames: RPDO1 and TPDO1/2 as configured in the object dictionary (COB-ID, valid
bit, transmission type, mapping; an RPDO of the wrong length is dropped with EMCY 0x8210 /
0x8220), the CiA 402 state machine from the controlword, and a motor whose velocity follows
the target on the ramps can-driver writes at start-up (0x6083 profile acceleration and
0x6084 profile deceleration, 8 rad/s^2 at the wheel; in Quick Stop Active the ramp 0x605A
names: 0x6085 for 2 and 6, 0x6084 for 1 and 5) so that stops take measurable time.

The harness (services/can-driver/tests/canopen_slaves.rs) owns can-driver and the
WheelCommand publisher. This script tells it what to do with `request: ...` lines on stdout
(`run V`, `quickstop`, `sigterm`) and is told on stdin (`sigterm T` with the time the signal
was sent, `exited CODE` once can-driver is gone). It prints `phase: NAME`, `check: NAME: ok`
and `py-figure: NAME VALUE` lines and exits 1 at the first failed check with the reason.

Every check is made on the frames python-can received, with their kernel timestamps, and on
the drives' own state. Each wait has a hang guard (AGV_HIL_WAIT_S, default 30 s). The only
time bounds asserted are the protocol's own (the heartbeat deadline); the slack allowed for
a slow machine is AGV_HIL_SLACK_S (default 0.25 s) and the measured values are printed.
"""

import math
import os
import struct
import sys
import threading
import time

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError

EDS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "emulated_drive.eds")
WAIT_S = float(os.environ.get("AGV_HIL_WAIT_S", "30"))
SLACK_S = float(os.environ.get("AGV_HIL_SLACK_S", "0.25"))

# can-driver's configuration as the harness writes it: deploy/config/vehicle.toml's defaults
# except the periods, twice as long: heartbeats every 200 ms (consumer time 600 ms), so that a
# stall of the emulated-CPU VM shorter than the deadline (3 periods) is not a heartbeat loss,
# and the cycle (SYNC, RPDOs, TPDOs) every 20 ms, so that these drives, which are Python on an
# emulated CPU, answer each SYNC before the next (at 10 ms they fell behind by hundreds of ms
# on a loaded machine). The rules are the same and every bound below is derived from these.
MASTER = 0x7F
HEARTBEAT_S = 0.2
HEARTBEAT_MS = round(HEARTBEAT_S * 1000)
MASTER_HEARTBEAT_S = 0.2
CONSUMER = (MASTER << 16) | 600  # 0x1016 sub 1: node 127, 600 ms
HEARTBEAT_MISSES = 3
PERIOD_S = 0.02
COUNTS_PER_WHEEL_REV = 4096 * 20
WHEEL = 2.0  # rad/s
TARGET = round(WHEEL * COUNTS_PER_WHEEL_REV / (2 * math.pi))  # 26076 counts/s
ACCEL = COUNTS_PER_WHEEL_REV / (2 * math.pi) * 8.0  # counts/s^2, 8 rad/s^2 at the wheel
# What can-driver writes to 0x6083, 0x6084 and 0x6085: vehicle.max_wheel_accel_rad_s2 (8 rad/s^2)
# in counts/s^2, rounded (104304).
RAMP = round(ACCEL)
AT_REST_COUNTS = 0.05 * COUNTS_PER_WHEEL_REV / (2 * math.pi)  # can-driver's at_rest_rad_s

# CiA 402 states (statusword values, without bits 4, 9, 10).
NOT_READY, SOD, RTSO, SO, OE, QSA, FAULT = (
    "Not Ready To Switch On",
    "Switch On Disabled",
    "Ready To Switch On",
    "Switched On",
    "Operation Enabled",
    "Quick Stop Active",
    "Fault",
)
STATUSWORD = {NOT_READY: 0x0000, SOD: 0x0040, RTSO: 0x0031, SO: 0x0033, OE: 0x0037,
              QSA: 0x0017, FAULT: 0x0008}
POWERED = (OE, QSA)
NMT_OPERATIONAL = 5


class Failed(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failed(what)


def ok(name):
    print(f"check: {name}: ok", flush=True)


def figure(name, value):
    print(f"py-figure: {name} {value}", flush=True)


DRIVES = {}
PHASE = [None, 0.0]  # the current phase's name and start (time.time())


def behind(since, until=None):
    """How far behind the bus the drives ran since `since`: per node the worst time from a
    SYNC (its kernel timestamp) to the drive's TPDOs sent, and how many SYNCs were answered
    more than a period late (python-can queues what the interpreter cannot keep up with, and
    a late TPDO tells can-driver a stale state)."""
    out = {}
    for n, d in DRIVES.items():
        late = [x for ts, x in d.late[:] if ts >= since and (until is None or ts < until)]
        out[n] = (max(late, default=0.0), sum(1 for x in late if x > PERIOD_S), len(late))
    return out


def describe_behind(since, until=None):
    return ", ".join(f"node {n}: worst {w * 1e3:.1f} ms, {k} of {m} SYNCs answered > {PERIOD_S * 1e3:.0f} ms late"
                     for n, (w, k, m) in behind(since, until).items())


def phase(name):
    """Starts phase `name`; prints how far behind the drives ran in the one before."""
    now = time.time()
    if PHASE[0] is not None:
        for n, (w, k, m) in behind(PHASE[1], now).items() if PHASE[0] != "drives-up" else ():
            figure(f"{PHASE[0]}_drive{n}_behind_max_ms", f"{w * 1e3:.1f}")
            figure(f"{PHASE[0]}_drive{n}_syncs_answered_late", f"{k}/{m}")
    PHASE[0], PHASE[1] = name, now
    if name is not None:
        print(f"phase: {name}", flush=True)


def request(what):
    print(f"request: {what}", flush=True)


class Recorder(can.Listener):
    """Every frame python-can received, with its kernel timestamp, and every frame this
    script sent, with the time taken just before the send: the frame was on the bus at that
    time or later, so a delay measured from it to a later frame is never too short (a thread
    preempted between the send and the clock read would make it so). No lock: a list's
    append and slice are atomic under the GIL, and the waits poll."""

    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        if msg.is_error_frame or msg.is_extended_id or msg.is_remote_frame:
            return
        self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data), True))

    def sent(self, ts, cid, data):
        """A frame this script sent at `ts` (read just before the send)."""
        self.frames.append((ts, cid, bytes(data), False))

    def mark(self):
        return len(self.frames)

    def since(self, start, end=None):
        return self.frames[start:end]

    def wait(self, start, pred, what, timeout=None):
        """The first frame at or after index `start` that `pred(ts, id, data)` accepts, and
        its index."""
        end = time.monotonic() + (timeout if timeout is not None else WAIT_S)
        i = start
        while True:
            frames = self.frames[i:]
            for k, f in enumerate(frames):
                if pred(f[0], f[1], f[2]):
                    return f, i + k
            i += len(frames)
            left = end - time.monotonic()
            if left <= 0:
                raise Failed(f"timed out ({WAIT_S} s) waiting for {what}")
            # Polled: a wake-up per frame would take the interpreter from the drives.
            time.sleep(min(left, 0.02))


class RawSender:
    """The frames this script produces every cycle (TPDOs, heartbeats, EMCY), written
    straight to python-can's socketcan socket: python-can's and python-canopen's send paths
    (a Message object, a lock, the frame packed field by field) cost more than the drives'
    whole cycle on the emulated CPU. The same socket, so python-can does not receive them
    back (no CAN_RAW_RECV_OWN_MSGS), and each is recorded as sent."""

    FRAME = struct.Struct("=IB3x8s")

    def __init__(self, rec):
        self.rec = rec
        self.sock = None

    def attach(self, bus):
        self.sock = bus.socket

    def send(self, cid, data):
        data = bytes(data)
        ts = time.time()
        self.sock.send(self.FRAME.pack(cid, len(data), data))
        self.rec.sent(ts, cid, data)


def u16(d, o=0):
    return struct.unpack_from("<H", d, o)[0]


def i32(d, o=0):
    return struct.unpack_from("<i", d, o)[0]


def rpdo_of(node):
    """RPDO1 of `node` (controlword, target) as can-driver sends it."""
    return lambda ts, cid, d: cid == 0x200 + node and len(d) == 6


def rpdo(node, pred):
    return lambda ts, cid, d: cid == 0x200 + node and len(d) == 6 and pred(u16(d), i32(d, 2))


def sdo_download(d):
    """(index, sub, value) of an expedited download request, else None."""
    if len(d) != 8 or d[0] & 0xE0 != 0x20 or not d[0] & 0x02:
        return None
    n = 4 - ((d[0] >> 2) & 3) if d[0] & 0x01 else 4
    return (u16(d, 1), d[3], int.from_bytes(d[4:4 + n], "little"))


class HeartbeatProducer:
    """The heartbeat producer of one node in a thread (python-canopen's NmtSlave uses the
    kernel's CAN_BCM socket for it, which a kernel with only can-raw lacks): NmtSlave's
    start/stop/update_heartbeat are pointed here, so 0x1017 writes and NMT states work as in
    python-canopen. `stop()` returns once no further heartbeat can be sent."""

    def __init__(self, raw, nmt, node_id):
        self.raw, self.nmt, self.cob = raw, nmt, 0x700 + node_id
        self.cond = threading.Condition()
        self.period = 0.0
        self.generation = 0
        nmt.start_heartbeat = self.start
        nmt.stop_heartbeat = self.stop
        nmt.update_heartbeat = lambda: None  # each beat reads the current state
        threading.Thread(target=self.run, daemon=True).start()

    def start(self, heartbeat_time_ms):
        with self.cond:
            self.period = heartbeat_time_ms / 1000.0
            self.generation += 1
            self.cond.notify_all()

    def stop(self):
        self.start(0)

    def run(self):
        with self.cond:
            while True:
                while self.period <= 0:
                    self.cond.wait()
                gen, period = self.generation, self.period
                due = time.monotonic() + period
                while self.generation == gen:
                    left = due - time.monotonic()
                    if left > 0:
                        self.cond.wait(left)
                        continue
                    self.raw.send(self.cob, [self.nmt._state])
                    due += period
                    if due < time.monotonic():
                        due = time.monotonic() + period


class Drive:
    """One CiA 402 drive in profile velocity mode on a python-canopen LocalNode."""

    def __init__(self, network, raw, node_id):
        self.id = node_id
        self.network = network
        self.raw = raw
        self.node = canopen.LocalNode(node_id, EDS)
        network.add_node(self.node)
        self.heartbeat = HeartbeatProducer(raw, self.node.nmt, node_id)
        self.node.add_write_callback(self.on_write)
        self.node.add_read_callback(self.on_read)
        self.lock = threading.RLock()
        self.cache = {}
        self.layout = None  # the PDOs as the object dictionary configures them
        self.set_data = self.node.set_data
        self.node.set_data = self.store
        self.state = NOT_READY
        self.cw = 0
        self.target = 0  # applied 0x60FF
        self.v = 0.0
        self.pos = 0.0
        self.t = None
        self.pending = None  # a synchronous RPDO's values, applied at the next SYNC
        self.syncs = 0
        self.last_tpdo = {}
        self.rpdos = []  # (ts, cw, target, velocity on arrival, state on arrival)
        self.violations = []  # power stage switched off with the wheel turning
        self.bad_length = []  # (ts, len)
        self.aborts = []  # (index, sub, code) this SDO server refused
        self.states = []  # (ts, state) transitions
        self.late = []  # (SYNC ts, s from the SYNC to this drive's TPDOs sent)

    # --- object dictionary -------------------------------------------------------------
    def store(self, index, subindex, data, check_writable=False):
        """python-canopen's set_data (the SDO server's write), then the cache is dropped."""
        with self.lock:
            self.set_data(index, subindex, data, check_writable)
            self.cache.clear()
            self.layout = None

    def od(self, index, sub=0):
        """An object's value as an unsigned integer (configuration objects cached: the
        drive reads its PDO configuration every SYNC, and Python is slow in the VM)."""
        key = (index, sub)
        v = self.cache.get(key)
        if v is None:
            v = int.from_bytes(self.node.get_data(index, sub), "little")
            if index < 0x2000 or index in (0x605A, 0x6060, 0x6083, 0x6084, 0x6085):
                self.cache[key] = v
        return v

    def od_signed(self, index, sub=0):
        raw = self.node.get_data(index, sub)
        return int.from_bytes(raw, "little", signed=True)

    def statusword(self):
        sw = STATUSWORD[self.state] | 0x0200  # remote
        if self.state == OE and abs(self.v - self.target) < 1.0:
            sw |= 0x0400  # target reached
        return sw

    def live(self, index):
        """The objects the drive itself produces, else None."""
        if index == 0x6041:
            return self.statusword()
        if index == 0x6064:
            return int(self.pos) & 0xFFFFFFFF
        if index == 0x606C:
            return int(round(self.v)) & 0xFFFFFFFF
        if index == 0x6061:
            return self.od(0x6060)
        return None

    def on_read(self, index, subindex, od, **kwargs):
        with self.lock:
            v = self.live(index)
            if v is None:
                return None
            if od.data_type in (canopen.objectdictionary.INTEGER32,):
                v = struct.unpack("<i", struct.pack("<I", v & 0xFFFFFFFF))[0]
            if od.data_type == canopen.objectdictionary.INTEGER8:
                v = struct.unpack("<b", struct.pack("<B", v & 0xFF))[0]
            return v

    def refuse(self, index, sub, code):
        self.aborts.append((index, sub, code))
        raise SdoAbortedError(code)

    def on_write(self, index, subindex, od, data, **kwargs):
        """Checks of what CiA 301 forbids, before python-canopen stores the value."""
        with self.lock:
            value = int.from_bytes(data, "little")
            if 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
                comm = index - 0x200
                if not self.od(comm, 1) & 0x80000000:
                    # Mapping of a valid PDO: device state forbids it.
                    self.refuse(index, subindex, 0x08000022)
                if subindex == 0:
                    check_bits = 0
                    for k in range(1, value + 1):
                        check_bits += self.od(index, k) & 0xFF
                    if value > 8 or check_bits > 64:
                        self.refuse(index, subindex, 0x06040042)
                else:
                    if self.od(index, 0) != 0:
                        self.refuse(index, subindex, 0x06040043)
                    obj_index, obj_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
                    try:
                        obj = self.node._find_object(obj_index, obj_sub)
                    except SdoAbortedError:
                        self.refuse(index, subindex, 0x06040041)
                    if not obj.pdo_mappable or len(obj) != bits:
                        self.refuse(index, subindex, 0x06040041)
            elif (0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF) and subindex == 1:
                old = self.od(index, 1)
                if not old & 0x80000000 and not value & 0x80000000 and (old & 0x7FF) != (value & 0x7FF):
                    self.refuse(index, subindex, 0x06090030)
            elif index == 0x6060 and value != 3:
                self.refuse(index, subindex, 0x06090030)  # profile velocity only
            elif index == 0x6040:
                self.apply_controlword(time.time(), value)
            elif index == 0x60FF:
                self.target = struct.unpack("<i", data)[0]

    # --- CiA 402 ---------------------------------------------------------------------
    def set_state(self, ts, state):
        if state != self.state:
            if self.state in POWERED and state not in POWERED and state != FAULT and abs(self.v) > 0.0:
                self.violations.append((ts, self.cw, self.state, state, self.v))
            self.state = state
            self.states.append((ts, state))

    def apply_controlword(self, ts, cw):
        self.motion(ts)
        prev, self.cw = self.cw, cw
        s = self.state
        if s == FAULT:
            if cw & 0x80 and not prev & 0x80:
                self.set_state(ts, SOD)
        elif cw & 0x82 == 0x00:  # disable voltage
            if s != NOT_READY:
                self.set_state(ts, SOD)
        elif cw & 0x86 == 0x02:  # quick stop
            if s == OE:
                self.set_state(ts, QSA)
            elif s in (RTSO, SO):
                self.set_state(ts, SOD)
        elif cw & 0x87 == 0x06:  # shutdown
            if s in (SOD, SO, OE):
                self.set_state(ts, RTSO)
        elif cw & 0x8F == 0x07:  # switch on / disable operation
            if s in (RTSO, OE):
                self.set_state(ts, SO)
        elif cw & 0x8F == 0x0F:  # (switch on +) enable operation
            if s in (RTSO, SO):
                self.set_state(ts, OE)
            elif s == QSA and self.od(0x605A) in (5, 6, 7, 8):
                self.set_state(ts, OE)  # transition 16

    def motion(self, ts):
        """The motor up to time ts: velocity follows the target within the acceleration
        limit (the quick stop ramp 0x6085 in Quick Stop Active)."""
        if self.t is None or ts <= self.t:
            self.t = ts if self.t is None else self.t
            return
        dt = ts - self.t
        self.t = ts
        if self.state == OE and not self.cw & 0x0100:
            want = float(self.target)
            slowing = abs(want) < abs(self.v) or want * self.v < 0
            accel = float(self.od(0x6084 if slowing else 0x6083) or ACCEL)
        elif self.state == QSA and self.od(0x605A) in (2, 6):
            want, accel = 0.0, float(self.od(0x6085) or ACCEL)
        elif self.state == QSA and self.od(0x605A) in (1, 5):
            want, accel = 0.0, float(self.od(0x6084) or ACCEL)
        else:
            want, accel = 0.0, ACCEL  # slow-down ramp, or coasting with the power stage off
        v0 = self.v
        step = accel * dt
        if abs(want - v0) <= step:
            self.v = want
        else:
            self.v = v0 + math.copysign(step, want - v0)
        self.pos += 0.5 * (v0 + self.v) * dt
        if self.state == QSA and self.v == 0.0 and self.od(0x605A) in (1, 2):
            self.set_state(ts, SOD)

    def power_on(self, ts):
        with self.lock:
            self.t = ts
            self.set_state(ts, SOD)  # Not Ready To Switch On -> Switch On Disabled by itself
        self.boot()

    def boot(self):
        # Boot-up (0x700+id: 0x00), then pre-operational: the heartbeat starts per 0x1017.
        self.node.nmt.send_command(0x81)
        self.node.nmt.send_command(0x80)

    def reset(self, ts, communication_only):
        with self.lock:
            for index in list(self.node.data_store):
                if not communication_only or 0x1000 <= index <= 0x1FFF:
                    del self.node.data_store[index]
            self.cache.clear()
            self.layout = None
            if not communication_only:
                self.target, self.cw = 0, 0
                self.set_state(ts, SOD)
        self.boot()

    # --- PDOs ----------------------------------------------------------------------------
    def mapping(self, map_index):
        return [(e >> 16, (e >> 8) & 0xFF, e & 0xFF)
                for e in (self.od(map_index, k) for k in range(1, self.od(map_index, 0) + 1))]

    def pdos(self):
        """The PDOs as the object dictionary configures them now, worked out once per change
        of the dictionary (an SDO write or a reset drops it): RPDO1 (COB-ID or None when not
        valid, synchronous, length in bytes, [(index, offset, bytes)]) and the valid TPDOs
        [(communication index, COB-ID, transmission type, [(index, sub, bytes)])]."""
        lay = self.layout
        if lay is None:
            cob = self.od(0x1400, 1)
            fields, off = [], 0
            for index, sub, bits in self.mapping(0x1600):
                fields.append((index, off, bits // 8))
                off += bits // 8
            rpdo = (None if cob & 0x80000000 else cob & 0x7FF, self.od(0x1400, 2) <= 240, off, fields)
            tpdos = []
            for comm in (0x1800, 0x1801):
                c = self.od(comm, 1)
                if not c & 0x80000000:
                    entries = [(i, s, b // 8) for i, s, b in self.mapping(comm + 0x200)]
                    tpdos.append((comm, c & 0x7FF, self.od(comm, 2), entries))
            lay = self.layout = (rpdo, tpdos)
        return lay

    def on_rpdo(self, ts, data, size, fields, synchronous):
        """RPDO1 (valid, and we are operational): dropped with EMCY if its length is wrong."""
        if len(data) != size:
            self.bad_length.append((ts, len(data)))
            code = 0x8210 if len(data) < size else 0x8220
            self.raw.send(0x80 + self.id, struct.pack("<HB5s", code, 0x10, b""))
            return
        cw, target = self.cw, None
        for index, off, n in fields:
            if index == 0x6040:
                cw = int.from_bytes(data[off:off + n], "little")
            elif index == 0x60FF:
                target = int.from_bytes(data[off:off + n], "little", signed=True)
        self.motion(ts)
        self.rpdos.append((ts, cw, target, self.v, self.state))
        if synchronous:
            self.pending = (cw, target)  # synchronous: takes effect at the next SYNC
        else:
            self.apply(ts, cw, target)

    def apply(self, ts, cw, target):
        if target is not None:
            self.target = target
            self.node.data_store.setdefault(0x60FF, {})[0] = struct.pack("<i", target)
        self.node.data_store.setdefault(0x6040, {})[0] = struct.pack("<H", cw)
        self.apply_controlword(ts, cw)

    def tpdo_data(self, entries):
        data = b""
        for index, sub, n in entries:
            v = self.live(index)
            if v is None:
                v = self.od(index, sub)
            data += (v & ((1 << (8 * n)) - 1)).to_bytes(n, "little")
        return data

    def on_sync(self, ts, tpdos):
        self.syncs += 1
        if self.pending is not None:
            cw, target = self.pending
            self.pending = None
            self.apply(ts, cw, target)
        self.motion(ts)
        for comm, cid, kind, entries in tpdos:
            data = self.tpdo_data(entries)
            if 1 <= kind <= 240:
                due = self.syncs % kind == 0
            elif kind == 0:
                due = self.last_tpdo.get(comm) != data
            else:
                due = False  # 254/255: event-driven, not used by can-driver
            if due:
                self.last_tpdo[comm] = data
                self.raw.send(cid, data)
        # How far behind the bus this drive runs: the SYNC's kernel time to its TPDOs sent.
        self.late.append((ts, time.time() - ts))

    def on_frame(self, ts, cid, data):
        with self.lock:
            if self.node.nmt._state != NMT_OPERATIONAL:
                return
            (cob, synchronous, size, fields), tpdos = self.pdos()
            if cid == cob:
                self.on_rpdo(ts, data, size, fields, synchronous)
            elif cid == 0x80 and len(data) <= 1:
                self.on_sync(ts, tpdos)

    def velocity_at(self, ts):
        with self.lock:
            self.motion(ts)
            return self.v


class Dispatcher(can.Listener):
    def __init__(self, drives):
        self.drives = drives

    def on_message_received(self, msg):
        # Not msg.is_rx: on vcan every frame is local (MSG_DONTROUTE). Only the master sends
        # what is handled here (NMT, SYNC, RPDOs).
        if msg.is_error_frame or msg.is_extended_id:
            return
        data = bytes(msg.data)
        try:
            if msg.arbitration_id == 0 and len(data) == 2 and data[0] in (0x81, 0x82):
                for d in self.drives.values():
                    if data[1] in (0, d.id):
                        d.reset(msg.timestamp, data[0] == 0x82)
                return
            for d in self.drives.values():
                d.on_frame(msg.timestamp, msg.arbitration_id, data)
        except Exception as e:  # a bug here must fail the test, not vanish in the notifier
            print(f"drives_vs_master: error in frame handling: {e!r}", file=sys.stderr, flush=True)
            os._exit(3)


class Stdin:
    """The harness's lines on stdin."""

    def __init__(self):
        self.lines = []
        self.cond = threading.Condition()
        threading.Thread(target=self.run, daemon=True).start()

    def run(self):
        for line in sys.stdin:
            with self.cond:
                self.lines.append(line.strip())
                self.cond.notify_all()

    def wait(self, word, timeout=None):
        end = time.monotonic() + (timeout if timeout is not None else WAIT_S)
        with self.cond:
            while True:
                for line in self.lines:
                    if line.split()[:1] == [word]:
                        self.lines.remove(line)
                        return line.split()[1:]
                left = end - time.monotonic()
                if left <= 0:
                    raise Failed(f"timed out waiting for `{word}` from the harness")
                self.cond.wait(left)


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    iface = sys.argv[1]
    print(f"drives_vs_master: python-canopen {canopen.__version__}, python-can {can.__version__}",
          flush=True)
    stdin = Stdin()
    rec = Recorder()
    raw = RawSender(rec)
    network = canopen.Network()
    network.listeners.insert(0, rec)
    drives = {n: Drive(network, raw, n) for n in (1, 2)}
    DRIVES.update(drives)
    network.listeners.append(Dispatcher(drives))
    # Our own frames are recorded when sent (receiving them back doubles the load, and the
    # drives must keep their heartbeat within its deadline on an emulated CPU).
    send = network.send_message

    def send_and_record(cid, data, remote=False):
        ts = time.time()
        send(cid, data, remote)
        rec.sent(ts, cid, data)

    network.send_message = send_and_record
    sys.setswitchinterval(0.001)
    network.connect(interface="socketcan", channel=iface)
    raw.attach(network.bus)
    try:
        run(rec, stdin, drives)
    finally:
        for d in drives.values():
            d.node.nmt.stop_heartbeat()
        network.disconnect()
    print("drives_vs_master: all checks passed", flush=True)
    return 0


def run(rec, stdin, drives):
    start = rec.mark()
    for d in drives.values():
        d.power_on(time.time())
    phase("drives-up")

    # (a) start-up ---------------------------------------------------------------------
    phase("a-startup")
    enabled = {}
    for n, d in drives.items():
        (nmt, i_nmt) = rec.wait(start, lambda ts, cid, x: cid == 0 and x == bytes([1, n]),
                                f"NMT start of node {n}")
        _, i_en = rec.wait(i_nmt, rpdo(n, lambda cw, t: cw == 0x0F), f"controlword 0x0F to node {n}")
        enabled[n] = i_en
        frames = rec.since(start, i_nmt)
        reqs = [sdo_download(x) for ts, cid, x, rx in frames if cid == 0x600 + n]
        check(all(r is not None for r in reqs), f"node {n}: an SDO request that is not an expedited download: {reqs}")
        distinct = [r for k, r in enumerate(reqs) if k == 0 or r != reqs[k - 1]]  # retries
        print(f"node {n}: {len(reqs)} SDO download requests ({len(distinct)} distinct) before NMT start",
              flush=True)
        for r in distinct:
            print(f"node {n}:   0x{r[0]:04X} sub {r[1]} = 0x{r[2]:X}", flush=True)
        expect = [(0x1017, 0, HEARTBEAT_MS)]
        for comm, entries in ((0x1400, [0x60400010, 0x60FF0020]), (0x1800, [0x60410010, 0x60640020]),
                              (0x1801, [0x606C0020])):
            base = {0x1400: 0x200, 0x1800: 0x180, 0x1801: 0x280}[comm] + n
            expect += [(comm, 1, 0x80000000 | base), (comm, 2, None), (comm + 0x200, 0, 0)]
            expect += [(comm + 0x200, k + 1, e) for k, e in enumerate(entries)]
            expect += [(comm + 0x200, 0, len(entries)), (comm, 1, base)]
        expect += [(0x60FF, 0, 0), (0x6060, 0, 3)]
        expect += [(0x6083, 0, RAMP), (0x6084, 0, RAMP), (0x6085, 0, RAMP), (0x605A, 0, 6)]
        expect += [(0x1016, 1, CONSUMER), (0x6007, 0, 3), (0x1400, 5, 250)]
        got = [(i, s, None if (i in (0x1400, 0x1800, 0x1801) and s == 2) else v) for i, s, v in distinct]
        check(sorted(got, key=str) == sorted(expect, key=str),
              f"node {n}: start-up writes {[(hex(i), s, v) for i, s, v in got]}, want (in some order) "
              f"{[(hex(i), s, v) for i, s, v in expect]}")
        check(distinct[0] == (0x1017, 0, HEARTBEAT_MS), f"node {n}: first write {distinct[0]}, want 0x1017 = {HEARTBEAT_MS}")
        order = [(r[0], r[1]) for r in distinct]
        check(order.index((0x60FF, 0)) < order.index((0x1016, 1)) and order.index((0x6060, 0)) < order.index((0x1016, 1)),
              f"node {n}: 0x60FF/0x6060 not before the supervision objects: {order}")
        check(all(order.index((i, 0)) < order.index((0x1016, 1)) for i in (0x6083, 0x6084, 0x6085, 0x605A)),
              f"node {n}: the ramps not before the supervision objects: {order}")
        for comm in (0x1800, 0x1801):
            kind = [v for i, s, v in distinct if i == comm and s == 2]
            check(kind and all(1 <= k <= 240 for k in kind), f"node {n}: 0x{comm:04X} sub 2 = {kind}, want synchronous")
        kind = [v for i, s, v in distinct if i == 0x1400 and s == 2]
        check(kind and all(k <= 240 or k >= 254 for k in kind), f"node {n}: 0x1400 sub 2 = {kind}, reserved")
        check(not d.aborts, f"node {n}: this SDO server refused {d.aborts}")
        responses = [x for ts, cid, x, rx in frames if cid == 0x580 + n]
        check(len(responses) == len(reqs) and all(x[0] == 0x60 for x in responses),
              f"node {n}: {len(reqs)} requests, responses {[x.hex() for x in responses]}")
        ok(f"node {n}: start-up SDO writes ({len(reqs)}), 0x1017 = {HEARTBEAT_MS}, 0x6083/0x6084/0x6085 = {RAMP}, "
           f"0x605A = 6, 0x1016:1 = 0x{CONSUMER:08X}, 0x6007 = 3, 0x1400:5 = 250")
        words = [u16(x) for ts, cid, x, rx in rec.since(i_nmt, i_en + 1) if cid == 0x200 + n and len(x) == 6]
        seq = [w for k, w in enumerate(words) if k == 0 or w != words[k - 1]]
        # Before the first TPDO has told it the drive's state, can-driver sends quick stop
        # (0x0002): it may be a drive still turning after a restart of the master; in Switch
        # On Disabled it changes nothing. Never a power-off word before the state is known.
        check(seq in ([0x06, 0x07, 0x0F], [0x02, 0x06, 0x07, 0x0F]),
              f"node {n}: controlwords after NMT start {[hex(w) for w in seq]}, want (0x2,) 0x6, 0x7, 0xF")
        ok(f"node {n}: NMT start, then controlword {' -> '.join(f'0x{w:02X}' for w in seq)}")
        check(d.state == OE, f"node {n}: state {d.state}")
    # The cycle in steady state: the next 1.5 s with both drives enabled (the start-up's SDO
    # traffic and this script's checks of it are over).
    quiet = rec.mark()
    time.sleep(1.5)
    frames = rec.since(start)
    syncs = [ts for ts, cid, x, rx in rec.since(quiet) if cid == 0x80]
    dt = [b - a for a, b in zip(syncs, syncs[1:])]
    check(len(dt) > 0.8 / PERIOD_S, f"only {len(syncs)} SYNCs in 1.5 s")
    # A SYNC carries at most the 1-byte counter (CiA 301 7.2.5); can-driver sends the
    # counter (1..240) although it configures no 0x1019 on the drives: printed, accepted.
    lens = sorted({len(x) for ts, cid, x, rx in frames if cid == 0x80})
    check(lens in ([0], [1]), f"SYNC data lengths {lens}")
    counters = [x[0] for ts, cid, x, rx in frames if cid == 0x80 and len(x) == 1]
    if counters:
        print(f"note: SYNC with a counter byte ({min(counters)}..{max(counters)}), 0x1019 not configured", flush=True)
    figure("sync_period_median_ms", f"{median(dt) * 1e3:.2f}")
    figure("sync_period_max_ms", f"{max(dt) * 1e3:.2f}")
    check(abs(median(dt) - PERIOD_S) < 0.0015,
          f"SYNC period median {median(dt) * 1e3:.2f} ms, want {PERIOD_S * 1e3:.0f}")
    beats = [(ts, x) for ts, cid, x, rx in frames if cid == 0x700 + MASTER]
    check(beats and all(x == b"\x05" for _, x in beats), f"master heartbeats {beats[:5]}")
    hb = [b[0] - a[0] for a, b in zip(beats, beats[1:])]
    figure("master_heartbeat_median_ms", f"{median(hb) * 1e3:.2f}")
    check(abs(median(hb) - MASTER_HEARTBEAT_S) < 0.01,
          f"master heartbeat period median {median(hb) * 1e3:.1f} ms, want {MASTER_HEARTBEAT_S * 1e3:.0f}")
    ok(f"SYNC every {median(dt) * 1e3:.1f} ms, master heartbeat 0x77F#05 every {median(hb) * 1e3:.1f} ms")

    # (b) at speed ---------------------------------------------------------------------
    phase("b-speed")
    at_speed(rec, drives, f"run {WHEEL}")
    ok(f"target velocity {TARGET} / {-TARGET} counts/s (2 rad/s), both drives at speed")

    # (c) heartbeat loss of node 2 ---------------------------------------------------------
    phase("c-heartbeat-loss")
    m = rec.mark()
    drives[2].node.nmt.stop_heartbeat()
    time.sleep(0.05)
    beats = [ts for ts, cid, x, rx in rec.since(0) if cid == 0x702]
    t_last = beats[-1]
    (qs, i_qs) = rec.wait(m, rpdo(2, lambda cw, t: cw == 0x0002), "quick stop 0x0002 to node 2")
    after = [f for f in rec.since(0) if f[0] > t_last]
    z = {}
    for n in (1, 2):
        z[n] = next((f for f in after if rpdo(n, lambda cw, t: t == 0)(f[0], f[1], f[2])), None)
        check(z[n] is not None, f"node {n}: no target 0 after node 2's last heartbeat")
    deadline = HEARTBEAT_MISSES * HEARTBEAT_S
    for n in (1, 2):
        lag = z[n][0] - t_last
        figure(f"c_last_heartbeat_to_zero_target_node{n}_ms", f"{lag * 1e3:.1f}")
        check(lag >= deadline - 0.001, f"node {n}: target 0 {lag * 1e3:.1f} ms after the last heartbeat: before the deadline")
        check(lag <= deadline + PERIOD_S + SLACK_S, f"node {n}: target 0 only {lag * 1e3:.1f} ms after the last heartbeat")
    lo, hi = sorted((z[1][0], z[2][0]))
    check(not any(lo < ts < hi and cid == 0x80 for ts, cid, x, rx in after),
          "the zero targets of the two drives are not in the same cycle")
    figure("c_last_heartbeat_to_quick_stop_ms", f"{(qs[0] - t_last) * 1e3:.1f}")
    ok("both drives got target 0 in one cycle within 3 heartbeat periods + a cycle, then 0x0002 to node 2")
    _, i_rest = rec.wait(i_qs, lambda ts, cid, x: cid == 0x282 and len(x) == 4 and i32(x) == 0, "node 2 at rest")
    check(drives[2].state == QSA, f"node 2 in {drives[2].state}")
    time.sleep(0.3)
    later = [f for f in rec.since(i_qs) if f[1] == 0x202]
    check(later and all(len(x) == 6 and u16(x) == 0x0002 and i32(x, 2) == 0 for _, _, x, _ in later),
          f"node 2 while silent: {[x.hex() for _, _, x, _ in later][:10]}")
    n1 = [f for f in rec.since(i_qs) if f[1] == 0x201]
    check(n1 and all(i32(x, 2) == 0 for _, _, x, _ in n1), "node 1 got a non-zero target while node 2 was lost")
    ok(f"node 2: 0x0002 in all {len(later)} RPDOs while silent, Quick Stop Active, at rest")
    m = rec.mark()
    drives[2].node.nmt.start_heartbeat(drives[2].od(0x1017))
    (_, i_start) = rec.wait(m, lambda ts, cid, x: cid == 0 and x == bytes([1, 2]), "NMT start of node 2 again")
    again = [sdo_download(x) for ts, cid, x, rx in rec.since(m, i_start) if cid == 0x602]
    check((0x1017, 0, HEARTBEAT_MS) in again and (0x1016, 1, CONSUMER) in again, f"node 2 reconfigured with {again}")
    at_speed(rec, drives, None)
    ok(f"node 2's heartbeat back: reconfigured ({len(again)} SDO writes), driving again")

    # (d) quick stop command -------------------------------------------------------------
    phase("d-quick-stop")
    m = rec.mark()
    request("quickstop")
    for n in (1, 2):
        rec.wait(m, rpdo(n, lambda cw, t: cw == 0x0002), f"0x0002 to node {n}")
    for n in (1, 2):
        rec.wait(m, lambda ts, cid, x: cid == 0x180 + n and len(x) == 6 and u16(x) & 0x6F == 0x07,
                 f"node {n} Quick Stop Active")
        rec.wait(m, lambda ts, cid, x: cid == 0x280 + n and len(x) == 4 and i32(x) == 0, f"node {n} at rest")
    time.sleep(0.3)
    check(all(d.state == QSA and d.v == 0.0 for d in drives.values()),
          f"after the quick stop: {[(d.state, d.v) for d in drives.values()]}")
    ok("quick stop: both drives 0x0002, Quick Stop Active, at rest")
    at_speed(rec, drives, f"run {WHEEL}")
    ok("Run: both drives back to Operation Enabled, at speed")

    # (e) SIGTERM at speed ---------------------------------------------------------------
    phase("e-sigterm")
    m = rec.mark()
    request("sigterm")
    t_term = float(stdin.wait("sigterm")[0])
    code = int(stdin.wait("exited")[0])
    time.sleep(0.1)
    check(code == 0, f"can-driver exited with {code}")
    frames = [f for f in rec.since(m) if f[0] >= t_term]
    for n, d in drives.items():
        mine = [(ts, u16(x), i32(x, 2)) for ts, cid, x, rx in frames if cid == 0x200 + n and len(x) == 6]
        first_zero = next((r for r in mine if r[2] == 0), None)
        shutdown = next((r for r in mine if r[1] == 0x0006), None)
        check(first_zero is not None, f"node {n}: no target 0 after SIGTERM")
        vel = [(round(ts - t_term, 3), i32(x)) for ts, cid, x, rx in frames if cid == 0x280 + n and len(x) == 4]
        check(shutdown is not None,
              f"node {n}: no shutdown 0x0006 after SIGTERM: last RPDOs {[(hex(c), t) for _, c, t in mine[-5:]]}, "
              f"TPDO2 (s after SIGTERM, counts/s) first {vel[:8]} last {vel[-4:]}, drive {d.state} v={d.v:.0f} target={d.target}; "
              f"RPDOs as applied (s, cw, target, v, state) {[(round(r[0] - t_term, 3), hex(r[1]), r[2], round(r[3]), r[4]) for r in d.rpdos if r[0] >= t_term][:12]}; "
              f"states {[(round(ts - t_term, 3), s) for ts, s in d.states if ts >= t_term - 1]}; "
              f"drives behind the bus since SIGTERM: {describe_behind(t_term)}")
        check(first_zero[1] in (0x000F, 0x0002), f"node {n}: first target 0 with 0x{first_zero[1]:04X}")
        before = [r for r in mine if r[0] < shutdown[0]]
        check(all(r[1] in (0x000F, 0x0002) for r in before),
              f"node {n}: before 0x0006: {sorted({hex(r[1]) for r in before})}")
        check(all(r[2] == 0 for r in before if r[0] >= first_zero[0]), f"node {n}: a non-zero target after the first zero")
        arrival = next(r for r in d.rpdos if r[0] == shutdown[0])
        check(arrival[3] == 0.0, f"node {n}: 0x0006 arrived with the wheel at {arrival[3]:.0f} counts/s")
        rest = next((ts for ts, cid, x, rx in frames
                     if cid == 0x280 + n and len(x) == 4 and abs(i32(x)) <= AT_REST_COUNTS), None)
        check(rest is not None and rest < shutdown[0], f"node {n}: no TPDO at rest before 0x0006")
        figure(f"e_last_velocity_before_shutdown_node{n}_counts_s",
               [i32(x) for ts, cid, x, rx in frames if cid == 0x280 + n and len(x) == 4 and ts < shutdown[0]][-1])
        figure(f"e_sigterm_to_zero_target_node{n}_ms", f"{(first_zero[0] - t_term) * 1e3:.1f}")
        figure(f"e_sigterm_to_rest_node{n}_ms", f"{(rest - t_term) * 1e3:.1f}")
        figure(f"e_sigterm_to_shutdown_node{n}_ms", f"{(shutdown[0] - t_term) * 1e3:.1f}")
        check(d.state == RTSO, f"node {n}: {d.state} after the stop, want Ready To Switch On")
    ok("SIGTERM: target 0 with 0x000F/0x0002, the wheels at rest, then 0x0006; can-driver exited 0")

    # Over the whole run --------------------------------------------------------------------
    for n, d in drives.items():
        check(not d.violations, f"node {n}: power stage switched off at speed: {d.violations}")
        check(not d.bad_length, f"node {n}: RPDOs of the wrong length: {d.bad_length}")
        check(not d.aborts, f"node {n}: SDO aborts: {d.aborts}")
    ok("never a power-off controlword at speed, every RPDO 6 bytes, no SDO refused")
    phase(None)


def at_speed(rec, drives, command):
    """Both drives at 2 rad/s (after `request: command`, if given)."""
    m = rec.mark()
    if command:
        request(command)
    for n, want in ((1, TARGET), (2, -TARGET)):
        rec.wait(m, rpdo(n, lambda cw, t: cw == 0x0F and abs(t - want) <= 1),
                 f"node {n}: target {want} counts/s with 0x000F")
        rec.wait(m, lambda ts, cid, x: cid == 0x280 + n and len(x) == 4 and abs(i32(x) - want) <= 1,
                 f"node {n} at {want} counts/s")
        check(drives[n].state == OE, f"node {n} in {drives[n].state}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Failed as e:
        print(f"drives_vs_master: FAILED: {e}", flush=True)
        print(f"drives_vs_master: in phase {PHASE[0]}, the drives behind the bus: {describe_behind(PHASE[1])}",
              flush=True)
        sys.exit(1)
