//! What only the latency benchmark reads.

use crate::{Header, assert_layout};

sample! {
    /// can-driver's receipt of one [`WheelCommand`](crate::WheelCommand): when it arrived, for the latency of the
    /// whole control chain (odometry sample -> pose -> command -> can-driver).
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct CommandReceipt {
        /// Common header; `origin_ns` is the command's origin (the odometry it was computed
        /// from), `stamp_ns` when the receipt was published.
        pub header: Header,
        /// The command's sequence number.
        pub command_seq: u64,
        /// When the controller published the command (its `stamp_ns`).
        pub command_stamp_ns: u64,
        /// When can-driver took the command from shared memory.
        pub received_ns: u64,
    }
}
assert_layout!(CommandReceipt, size = 48, align = 8, {
    header: 0, command_seq: 24, command_stamp_ns: 32, received_ns: 40
});
