//! Node ids and COB-IDs of the CiA 301 predefined connection set.
//!
//! A COB-ID (the 11-bit CAN identifier) is a 4-bit function code followed by a 7-bit node id.
//! [`CobKind::classify`] splits an incoming identifier into the service it belongs to by
//! default; [`CobKind::cob_id`] is the inverse. PDO COB-IDs are reconfigurable on a node, so
//! the PDO classification here is only the default one; see [`crate::pdo`] for configured
//! mappings.

use core::fmt;

/// COB-ID of NMT commands (master to all nodes).
pub const NMT_COB_ID: u16 = 0x000;
/// COB-ID of SYNC.
pub const SYNC_COB_ID: u16 = 0x080;
/// COB-ID of the TIME stamp object.
pub const TIME_COB_ID: u16 = 0x100;
/// Base of EMCY COB-IDs: `0x080 + node`.
pub const EMCY_BASE: u16 = 0x080;
/// Bases of TPDO1..4 COB-IDs (node to master): `0x180 / 0x280 / 0x380 / 0x480 + node`.
pub const TPDO_BASE: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
/// Bases of RPDO1..4 COB-IDs (master to node): `0x200 / 0x300 / 0x400 / 0x500 + node`.
pub const RPDO_BASE: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
/// Base of SDO response COB-IDs (server, i.e. the node, to client): `0x580 + node`.
pub const SDO_RESPONSE_BASE: u16 = 0x580;
/// Base of SDO request COB-IDs (client to server, i.e. the node): `0x600 + node`.
pub const SDO_REQUEST_BASE: u16 = 0x600;
/// Base of heartbeat / boot-up COB-IDs: `0x700 + node`.
pub const HEARTBEAT_BASE: u16 = 0x700;

/// A CANopen node id, 1 to 127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(u8);

/// A node id outside 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeIdError {
    /// The value that was given.
    pub value: u8,
}

impl fmt::Display for NodeIdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "CANopen node id {} is out of range (valid: 1 to 127)",
            self.value
        )
    }
}

impl core::error::Error for NodeIdError {}

impl NodeId {
    /// The smallest node id, 1.
    pub const MIN: NodeId = NodeId(1);
    /// The largest node id, 127.
    pub const MAX: NodeId = NodeId(127);

    /// A node id; fails outside 1..=127.
    pub const fn new(value: u8) -> Result<NodeId, NodeIdError> {
        if value >= 1 && value <= 127 {
            Ok(NodeId(value))
        } else {
            Err(NodeIdError { value })
        }
    }

    /// The node id as a number, 1 to 127.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// The node id as a COB-ID offset.
    pub(crate) const fn offset(self) -> u16 {
        self.0 as u16
    }
}

impl TryFrom<u8> for NodeId {
    type Error = NodeIdError;
    fn try_from(value: u8) -> Result<Self, Self::Error> {
        NodeId::new(value)
    }
}

impl From<NodeId> for u8 {
    fn from(n: NodeId) -> u8 {
        n.0
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// The service an 11-bit identifier belongs to in the CiA 301 predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CobKind {
    /// 0x000: NMT command.
    Nmt,
    /// 0x080: SYNC.
    Sync,
    /// 0x100: TIME stamp.
    Time,
    /// 0x081..=0x0FF: EMCY from a node.
    Emergency(NodeId),
    /// TPDO1..4 of a node (node to master).
    Tpdo {
        /// PDO number, 1 to 4.
        number: u8,
        /// Producing node.
        node: NodeId,
    },
    /// RPDO1..4 of a node (master to node).
    Rpdo {
        /// PDO number, 1 to 4.
        number: u8,
        /// Consuming node.
        node: NodeId,
    },
    /// 0x581..=0x5FF: SDO response from a node (server to client).
    SdoResponse(NodeId),
    /// 0x601..=0x67F: SDO request to a node (client to server).
    SdoRequest(NodeId),
    /// 0x701..=0x77F: heartbeat or boot-up of a node.
    Heartbeat(NodeId),
    /// Any other identifier (unassigned, LSS, a restricted range, or node id 0 where a node
    /// is required). Carries the identifier.
    Other(u16),
}

impl CobKind {
    /// Classifies an identifier by function code (bits 10..7) and node id (bits 6..0).
    pub const fn classify(id: u16) -> CobKind {
        if id > crate::frame::MAX_STANDARD_ID {
            return CobKind::Other(id);
        }
        let function = id >> 7;
        let node = match NodeId::new((id & 0x7F) as u8) {
            Ok(n) => n,
            Err(_) => {
                return match id {
                    NMT_COB_ID => CobKind::Nmt,
                    SYNC_COB_ID => CobKind::Sync,
                    TIME_COB_ID => CobKind::Time,
                    _ => CobKind::Other(id),
                };
            }
        };
        match function {
            0x1 => CobKind::Emergency(node),
            0x3 => CobKind::Tpdo { number: 1, node },
            0x4 => CobKind::Rpdo { number: 1, node },
            0x5 => CobKind::Tpdo { number: 2, node },
            0x6 => CobKind::Rpdo { number: 2, node },
            0x7 => CobKind::Tpdo { number: 3, node },
            0x8 => CobKind::Rpdo { number: 3, node },
            0x9 => CobKind::Tpdo { number: 4, node },
            0xA => CobKind::Rpdo { number: 4, node },
            0xB => CobKind::SdoResponse(node),
            0xC => CobKind::SdoRequest(node),
            0xE => CobKind::Heartbeat(node),
            _ => CobKind::Other(id),
        }
    }

    /// The identifier of this service; the inverse of [`CobKind::classify`].
    ///
    /// A PDO number outside 1..=4 (only constructible by hand) yields the TPDO1/RPDO1 base.
    pub const fn cob_id(self) -> u16 {
        match self {
            CobKind::Nmt => NMT_COB_ID,
            CobKind::Sync => SYNC_COB_ID,
            CobKind::Time => TIME_COB_ID,
            CobKind::Emergency(n) => EMCY_BASE + n.offset(),
            CobKind::Tpdo { number, node } => pdo_base(&TPDO_BASE, number) + node.offset(),
            CobKind::Rpdo { number, node } => pdo_base(&RPDO_BASE, number) + node.offset(),
            CobKind::SdoResponse(n) => SDO_RESPONSE_BASE + n.offset(),
            CobKind::SdoRequest(n) => SDO_REQUEST_BASE + n.offset(),
            CobKind::Heartbeat(n) => HEARTBEAT_BASE + n.offset(),
            CobKind::Other(id) => id,
        }
    }

    /// The node this identifier belongs to, if it is a per-node service.
    pub const fn node(self) -> Option<NodeId> {
        match self {
            CobKind::Emergency(n)
            | CobKind::SdoResponse(n)
            | CobKind::SdoRequest(n)
            | CobKind::Heartbeat(n)
            | CobKind::Tpdo { node: n, .. }
            | CobKind::Rpdo { node: n, .. } => Some(n),
            CobKind::Nmt | CobKind::Sync | CobKind::Time | CobKind::Other(_) => None,
        }
    }
}

const fn pdo_base(bases: &[u16; 4], number: u8) -> u16 {
    match number {
        2 => bases[1],
        3 => bases[2],
        4 => bases[3],
        _ => bases[0],
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn n(v: u8) -> NodeId {
        NodeId::new(v).unwrap()
    }

    #[test]
    fn test_node_id_range() {
        assert!(NodeId::new(0).is_err());
        assert!(NodeId::new(128).is_err());
        assert_eq!(NodeId::new(127).unwrap().get(), 127);
        assert_eq!(
            NodeId::new(0).unwrap_err().to_string(),
            "CANopen node id 0 is out of range (valid: 1 to 127)"
        );
    }

    #[test]
    fn test_classify() {
        assert_eq!(CobKind::classify(0x000), CobKind::Nmt);
        assert_eq!(CobKind::classify(0x080), CobKind::Sync);
        assert_eq!(CobKind::classify(0x100), CobKind::Time);
        assert_eq!(CobKind::classify(0x081), CobKind::Emergency(n(1)));
        assert_eq!(
            CobKind::classify(0x181),
            CobKind::Tpdo {
                number: 1,
                node: n(1)
            }
        );
        assert_eq!(
            CobKind::classify(0x282),
            CobKind::Tpdo {
                number: 2,
                node: n(2)
            }
        );
        assert_eq!(
            CobKind::classify(0x201),
            CobKind::Rpdo {
                number: 1,
                node: n(1)
            }
        );
        assert_eq!(
            CobKind::classify(0x57F),
            CobKind::Rpdo {
                number: 4,
                node: n(127)
            }
        );
        assert_eq!(CobKind::classify(0x581), CobKind::SdoResponse(n(1)));
        assert_eq!(CobKind::classify(0x601), CobKind::SdoRequest(n(1)));
        assert_eq!(CobKind::classify(0x701), CobKind::Heartbeat(n(1)));
        // Node 0 where a node is needed, function code 0xD and 0xF (LSS), out of range.
        assert_eq!(CobKind::classify(0x180), CobKind::Other(0x180));
        assert_eq!(CobKind::classify(0x001), CobKind::Other(0x001));
        assert_eq!(CobKind::classify(0x681), CobKind::Other(0x681));
        assert_eq!(CobKind::classify(0x7E5), CobKind::Other(0x7E5));
        assert_eq!(CobKind::classify(0x800), CobKind::Other(0x800));
    }

    #[test]
    fn test_classify_inverse_on_every_id() {
        for id in 0..=0x7FFu16 {
            assert_eq!(CobKind::classify(id).cob_id(), id, "id 0x{id:03X}");
        }
    }
}
