//! The mode/function pairs of every message, as constants usable in `match` patterns.
//!
//! Each constant is named by its two ASCII letters. `Pv`, `Pw` and `PV` differ only in
//! case, so the lower-case ones are spelt `PV_LOWER` and `PW_LOWER`.

use crate::frame::Code;

/// `SA`: enter standby.
pub const SA: Code = Code::new(b'S', b'A');
/// `SV`: software version.
pub const SV: Code = Code::new(b'S', b'V');
/// `SS`: serial number.
pub const SS: Code = Code::new(b'S', b'S');
/// `SU`: rotation direction (Player `rotateDirection`).
pub const SU: Code = Code::new(b'S', b'U');
/// `SR`: read reflector position.
pub const SR: Code = Code::new(b'S', b'R');
/// `SD`: delete reflector.
pub const SD: Code = Code::new(b'S', b'D');
/// `SC`: change reflector position.
pub const SC: Code = Code::new(b'S', b'C');
/// `SI`: insert reflector.
pub const SI: Code = Code::new(b'S', b'I');
/// `RG`: get reflector radius (also the reply to `RS`).
pub const RG: Code = Code::new(b'R', b'G');
/// `RS`: set reflector radius.
pub const RS: Code = Code::new(b'R', b'S');
/// `MA`: enter mapping mode.
pub const MA: Code = Code::new(b'M', b'A');
/// `MS`: start mapping (also the reply to `MM` and `MN`).
pub const MS: Code = Code::new(b'M', b'S');
/// `MM`: mapping measurement.
pub const MM: Code = Code::new(b'M', b'M');
/// `MN`: negative mapping measurement.
pub const MN: Code = Code::new(b'M', b'N');
/// `MR`: read mapped reflector.
pub const MR: Code = Code::new(b'M', b'R');
/// `PA`: enter positioning mode (also the reply to `PN`).
pub const PA: Code = Code::new(b'P', b'A');
/// `PN`: enter positioning mode with input.
pub const PN: Code = Code::new(b'P', b'N');
/// `PP`: position request (also the reply to `Pv`, `Pw`, `PV`).
pub const PP: Code = Code::new(b'P', b'P');
/// `Pv`: position request with speed.
pub const PV_LOWER: Code = Code::new(b'P', b'v');
/// `Pw`: position request with speed and angular velocity.
pub const PW_LOWER: Code = Code::new(b'P', b'w');
/// `PV`: position request with absolute speed and angular velocity.
pub const PV: Code = Code::new(b'P', b'V');
/// `PL`: select layer.
pub const PL: Code = Code::new(b'P', b'L');
/// `PM`: select layer with a starting position.
pub const PM: Code = Code::new(b'P', b'M');
/// `PO`: set action radii.
pub const PO: Code = Code::new(b'P', b'O');
/// `PC`: use the N nearest reflectors.
pub const PC: Code = Code::new(b'P', b'C');
/// `UA`: enter upload mode.
pub const UA: Code = Code::new(b'U', b'A');
/// `UR`: upload (read) the next reflector of a layer.
pub const UR: Code = Code::new(b'U', b'R');
/// `DA`: enter download mode.
pub const DA: Code = Code::new(b'D', b'A');
/// `DR`: download (write) one reflector.
pub const DR: Code = Code::new(b'D', b'R');
/// Function byte of an error reply (any mode).
pub const ERROR_FUNCTION: u8 = b'E';
