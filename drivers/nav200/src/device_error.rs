//! The NAV200's error reply: function `E`, data F0 F1 F2 F3.
//!
//! Source: Player `nav200.h` (`struct ErrorBytes`: F0 "function byte of the last command",
//! F1 "error class", F2 "error group", F3 "error specification") and `Nav200::PrintErrorMsg`,
//! whose texts name the values below. Values outside those lists are kept raw: the typed
//! accessors return `None` for them and nothing is lost.

use core::fmt;

use crate::frame::fmt_ascii;

macro_rules! coded_enum {
    (
        $(#[$meta:meta])*
        $name:ident { $( $(#[$vmeta:meta])* $variant:ident = $value:literal => $text:literal, )+ }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value, )+
        }

        impl $name {
            /// Every named value, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The value for a wire byte, or `None` if Player's list does not name it.
            pub const fn from_raw(raw: u8) -> Option<Self> {
                match raw {
                    $( $value => Some($name::$variant), )+
                    _ => None,
                }
            }

            /// The wire byte.
            pub const fn raw(self) -> u8 {
                self as u8
            }

            /// Player's text for this value (lower case, without punctuation).
            pub const fn description(self) -> &'static str {
                match self {
                    $( $name::$variant => $text, )+
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.description())
            }
        }
    };
}

coded_enum! {
    /// F1, the error class.
    ErrorClass {
        /// 1: "User's software error".
        UserSoftware = 1 => "user's software error",
        /// 2: "Error class: Transputer".
        Transputer = 2 => "transputer",
        /// 3: "Error in the connection between TPU and sensor".
        TpuSensorConnection = 3 => "connection between TPU and sensor",
        /// 4: "Spurious measurement".
        SpuriousMeasurement = 4 => "spurious measurement",
        /// 5: "Spurious angular measurement".
        SpuriousAngularMeasurement = 5 => "spurious angular measurement",
        /// 6: "Error in connection to reflector memory".
        ReflectorMemory = 6 => "connection to reflector memory",
        /// 7: "Error in connection between user computer and TPU (RS-232 interface)".
        HostConnection = 7 => "connection between user computer and TPU (RS-232)",
    }
}

coded_enum! {
    /// F2, the error group: the part of the device or the mode the error belongs to.
    ErrorGroup {
        /// 1: "input/output, telegram traffic".
        InputOutput = 1 => "input/output, telegram traffic",
        /// 2: "standby mode".
        Standby = 2 => "standby mode",
        /// 3: "handling reference reflectors".
        ReferenceReflectors = 3 => "handling reference reflectors",
        /// 4: "download mode".
        Download = 4 => "download mode",
        /// 5: "upload mode".
        Upload = 5 => "upload mode",
        /// 6: "mapping mode".
        Mapping = 6 => "mapping mode",
        /// 7: "positioning mode".
        Positioning = 7 => "positioning mode",
        /// 8: "test mode".
        Test = 8 => "test mode",
        /// 9: "navigation operation, general".
        Navigation = 9 => "navigation operation, general",
    }
}

coded_enum! {
    /// F3, the error specification.
    ErrorDetail {
        /// 1: "Unknown command".
        UnknownCommand = 1 => "unknown command",
        /// 2: "Command(function) not implemented".
        NotImplemented = 2 => "command (function) not implemented",
        /// 3: "Wrong Command".
        WrongCommand = 3 => "wrong command",
        /// 4: "Reflector not available".
        ReflectorNotAvailable = 4 => "reflector not available",
        /// 5: "Wrong reflector number".
        WrongReflectorNumber = 5 => "wrong reflector number",
        /// 6: "Wrong data block".
        WrongDataBlock = 6 => "wrong data block",
        /// 7: "Input not possible".
        InputNotPossible = 7 => "input not possible",
        /// 8: "Invalid layer".
        InvalidLayer = 8 => "invalid layer",
        /// 9: "No reflectors in layer".
        NoReflectorsInLayer = 9 => "no reflectors in layer",
        /// 10: "All reflectors transferred".
        AllReflectorsTransferred = 10 => "all reflectors transferred",
        /// 11: "Communication error".
        CommunicationError = 11 => "communication error",
        /// 12: "Error in the initialisation of reference reflectors".
        ReflectorInitialisation = 12 => "initialisation of reference reflectors",
        /// 13: "Wrong radii during input of effective range".
        WrongRadii = 13 => "wrong radii during input of effective range",
        /// 14: "Flash EPROM not functional".
        FlashEprom = 14 => "flash EPROM not functional",
        /// 15: "Wrong reflector radius".
        WrongReflectorRadius = 15 => "wrong reflector radius",
    }
}

/// An error reply from the device (function byte `E`), with every byte kept raw.
///
/// The mode byte of an error reply is not documented (Player only tests the function byte),
/// so it is kept as received and emitted as given. (The [`Deframer`](crate::Deframer) only
/// passes frames whose mode and function bytes are printable ASCII, so a simulator should
/// use a letter, e.g. the mode of the failed command.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DeviceError {
    /// Mode byte of the error frame, as received.
    pub mode: u8,
    /// F0: the function byte of the command that failed (ASCII, e.g. `b'P'`).
    pub function: u8,
    /// F1: error class, see [`DeviceError::class`].
    pub class: u8,
    /// F2: error group, see [`DeviceError::group`].
    pub group: u8,
    /// F3: error detail, see [`DeviceError::detail`].
    pub detail: u8,
}

impl DeviceError {
    /// F1 as a named class, if Player names it.
    pub const fn class(&self) -> Option<ErrorClass> {
        ErrorClass::from_raw(self.class)
    }

    /// F2 as a named group, if Player names it.
    pub const fn group(&self) -> Option<ErrorGroup> {
        ErrorGroup::from_raw(self.group)
    }

    /// F3 as a named detail, if Player names it.
    pub const fn detail(&self) -> Option<ErrorDetail> {
        ErrorDetail::from_raw(self.detail)
    }
}

fn fmt_named<T: fmt::Display>(
    f: &mut fmt::Formatter<'_>,
    label: &str,
    raw: u8,
    named: Option<T>,
) -> fmt::Result {
    match named {
        Some(n) => write!(f, "{label} {raw} ({n})"),
        None => write!(f, "{label} {raw} (unknown)"),
    }
}

impl fmt::Display for DeviceError {
    /// `NAV200 error reply to command function 'P': class 4 (spurious measurement),
    /// group 7 (positioning mode), detail 9 (no reflectors in layer)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("NAV200 error reply to command function '")?;
        fmt_ascii(f, self.function)?;
        f.write_str("': ")?;
        fmt_named(f, "class", self.class, self.class())?;
        f.write_str(", ")?;
        fmt_named(f, "group", self.group, self.group())?;
        f.write_str(", ")?;
        fmt_named(f, "detail", self.detail, self.detail())
    }
}

impl std::error::Error for DeviceError {}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn test_named_values() {
        assert_eq!(ErrorClass::ALL.len(), 7);
        assert_eq!(ErrorGroup::ALL.len(), 9);
        assert_eq!(ErrorDetail::ALL.len(), 15);
        for (i, c) in ErrorDetail::ALL.iter().enumerate() {
            assert_eq!(usize::from(c.raw()), i + 1);
            assert_eq!(ErrorDetail::from_raw(c.raw()), Some(*c));
        }
        assert_eq!(ErrorClass::from_raw(0), None);
        assert_eq!(ErrorClass::from_raw(8), None);
        assert_eq!(ErrorDetail::from_raw(16), None);
    }

    #[test]
    fn test_display() {
        let e = DeviceError {
            mode: b'P',
            function: b'P',
            class: 4,
            group: 7,
            detail: 9,
        };
        assert_eq!(e.class(), Some(ErrorClass::SpuriousMeasurement));
        assert_eq!(e.group(), Some(ErrorGroup::Positioning));
        assert_eq!(e.detail(), Some(ErrorDetail::NoReflectorsInLayer));
        assert_eq!(
            e.to_string(),
            "NAV200 error reply to command function 'P': class 4 (spurious measurement), \
             group 7 (positioning mode), detail 9 (no reflectors in layer)"
        );
        let e = DeviceError {
            mode: 0,
            function: 0,
            class: 99,
            group: 0,
            detail: 200,
        };
        assert_eq!(
            e.to_string(),
            "NAV200 error reply to command function '<0x00>': class 99 (unknown), \
             group 0 (unknown), detail 200 (unknown)"
        );
    }
}
