//! A tiny fake CiA 402 drive: the power state machine driven by controlwords, and an SDO
//! server over a small object dictionary. Just enough to test the master against.

use std::collections::BTreeMap;

use agv_canopen::sdo::SdoResponseKind;
use agv_canopen::{
    AbortCode, Cia402State, Frame, NodeId, SdoData, SdoRequest, SdoRequestKind, SdoResponse,
};

/// Power state machine of the fake drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    NotReady,
    SwitchOnDisabled,
    Ready,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

pub const ALL_STATES: [State; 8] = [
    State::NotReady,
    State::SwitchOnDisabled,
    State::Ready,
    State::SwitchedOn,
    State::OperationEnabled,
    State::QuickStopActive,
    State::FaultReactionActive,
    State::Fault,
];

impl State {
    pub fn cia402(self) -> Cia402State {
        match self {
            State::NotReady => Cia402State::NotReadyToSwitchOn,
            State::SwitchOnDisabled => Cia402State::SwitchOnDisabled,
            State::Ready => Cia402State::ReadyToSwitchOn,
            State::SwitchedOn => Cia402State::SwitchedOn,
            State::OperationEnabled => Cia402State::OperationEnabled,
            State::QuickStopActive => Cia402State::QuickStopActive,
            State::FaultReactionActive => Cia402State::FaultReactionActive,
            State::Fault => Cia402State::Fault,
        }
    }
}

#[derive(Debug, Clone)]
pub struct FakeDrive {
    pub state: State,
    /// The fault condition is still present: fault reset does nothing.
    pub fault_present: bool,
    /// Quick stop option code 5..8: stay in Quick Stop Active, allow transition 16.
    /// Otherwise (1..4) the drive falls to Switch On Disabled after braking.
    pub quick_stop_holds: bool,
    /// Bit 9 of the statusword; when false, controlwords are ignored (local control).
    pub remote: bool,
    /// Applied controlwords, in order.
    pub received: Vec<u16>,
    last_cw: u16,
}

impl FakeDrive {
    pub fn new(state: State) -> Self {
        FakeDrive {
            state,
            fault_present: false,
            quick_stop_holds: true,
            remote: true,
            received: Vec::new(),
            last_cw: 0,
        }
    }

    pub fn statusword(&self) -> u16 {
        let base = match self.state {
            State::NotReady => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::Ready => 0x0021,
            State::SwitchedOn => 0x0033,
            State::OperationEnabled => 0x0037,
            State::QuickStopActive => 0x0017,
            State::FaultReactionActive => 0x001F,
            State::Fault => 0x0008,
        };
        if self.remote { base | 0x0200 } else { base }
    }

    /// Raises a fault (the drive reacts, then sits in Fault).
    pub fn raise_fault(&mut self) {
        self.state = State::FaultReactionActive;
        self.fault_present = true;
    }

    /// One control cycle: the drive receives `cw` and moves.
    pub fn apply(&mut self, cw: u16) {
        use State::*;
        self.received.push(cw);
        let rising_reset = cw & 0x80 != 0 && self.last_cw & 0x80 == 0;
        self.last_cw = cw;
        // Automatic transitions happen whatever the master sends.
        match self.state {
            NotReady => {
                self.state = SwitchOnDisabled;
                return;
            }
            FaultReactionActive => {
                self.state = Fault;
                return;
            }
            QuickStopActive if !self.quick_stop_holds => {
                self.state = SwitchOnDisabled;
                return;
            }
            _ => {}
        }
        if !self.remote {
            return;
        }
        if self.state == Fault {
            if rising_reset && !self.fault_present {
                self.state = SwitchOnDisabled;
            }
            return;
        }
        if cw & 0x80 != 0 {
            return; // fault reset bit outside Fault: no command
        }
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        let disable_voltage = cw & 0x82 == 0x00;
        let quick_stop = cw & 0x86 == 0x02;
        self.state = match self.state {
            SwitchOnDisabled if shutdown => Ready,
            Ready if switch_on => SwitchedOn,
            Ready if enable => OperationEnabled, // 3 + 4
            Ready if disable_voltage || quick_stop => SwitchOnDisabled,
            SwitchedOn if enable => OperationEnabled,
            SwitchedOn if shutdown => Ready,
            SwitchedOn if disable_voltage || quick_stop => SwitchOnDisabled,
            OperationEnabled if switch_on => SwitchedOn,
            OperationEnabled if shutdown => Ready,
            OperationEnabled if disable_voltage => SwitchOnDisabled,
            OperationEnabled if quick_stop => QuickStopActive,
            QuickStopActive if disable_voltage => SwitchOnDisabled,
            QuickStopActive if enable => OperationEnabled,
            s => s,
        };
    }
}

/// An SDO server over a small object dictionary (values as u32 with their size).
#[derive(Debug, Clone)]
pub struct FakeSdoServer {
    pub node: NodeId,
    pub objects: BTreeMap<(u16, u8), (u32, u8)>,
    pub writes: Vec<(u16, u8, u32)>,
}

impl FakeSdoServer {
    /// The objects our start-up configuration touches.
    pub fn with_drive_objects(node: NodeId) -> Self {
        let mut objects = BTreeMap::new();
        objects.insert((0x1017, 0), (0, 2));
        for comm in [0x1400u16, 0x1800, 0x1801] {
            objects.insert((comm, 1), (0, 4));
            objects.insert((comm, 2), (0, 1));
        }
        for map in [0x1600u16, 0x1A00, 0x1A01] {
            objects.insert((map, 0), (0, 1));
            for sub in 1..=8 {
                objects.insert((map, sub), (0, 4));
            }
        }
        objects.insert((0x6040, 0), (0, 2));
        objects.insert((0x6041, 0), (0x0240, 2));
        objects.insert((0x6060, 0), (0, 1));
        objects.insert((0x60FF, 0), (0, 4));
        FakeSdoServer {
            node,
            objects,
            writes: Vec::new(),
        }
    }

    /// Answers a request frame addressed to this node; `None` for any other frame.
    pub fn answer(&mut self, frame: &Frame) -> Option<Frame> {
        let req = SdoRequest::parse(frame).ok()?;
        if req.node != self.node {
            return None;
        }
        let kind = match (req.kind, self.objects.get_mut(&(req.index, req.subindex))) {
            (SdoRequestKind::Abort(_), _) => return None,
            (_, None) => SdoResponseKind::Abort(AbortCode::NO_OBJECT),
            (SdoRequestKind::Upload, Some((v, size))) => SdoResponseKind::Upload(
                SdoData::new(&v.to_le_bytes()[..usize::from(*size)]).unwrap(),
            ),
            (SdoRequestKind::Download(d), Some((v, size))) => {
                if d.size_indicated() && d.len() != *size {
                    SdoResponseKind::Abort(AbortCode::LENGTH_MISMATCH)
                } else {
                    *v = d.to_u32();
                    self.writes.push((req.index, req.subindex, d.to_u32()));
                    SdoResponseKind::Download
                }
            }
        };
        Some(
            SdoResponse {
                node: req.node,
                index: req.index,
                subindex: req.subindex,
                kind,
            }
            .emit(),
        )
    }

    pub fn value(&self, index: u16, sub: u8) -> Option<u32> {
        self.objects.get(&(index, sub)).map(|(v, _)| *v)
    }
}
