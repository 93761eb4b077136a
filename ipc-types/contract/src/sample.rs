//! How a sample type becomes shareable: `#[repr(C)]`, every field itself shareable, and an
//! iceoryx2 type name that carries the contract's version.

/// The contract's version as a literal, the one place it is spelled: [`crate::service::VERSION`],
/// the service names' prefix and every sample's iceoryx2 type name are built from it.
macro_rules! contract_version {
    () => {
        1
    };
}

/// Defines a shared-memory sample: the struct with `#[repr(C)]` and its
/// [`ZeroCopySend`](crate::ZeroCopySend) implementation, whose iceoryx2 type name is
/// `agv::v<VERSION>::<Name>`; every field's type is checked at compile time to be
/// `ZeroCopySend` itself (what iceoryx2's derive checks), so no pointer can slip into shared
/// memory.
macro_rules! sample {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $($(#[$fmeta:meta])* pub $field:ident : $ty:ty),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        pub struct $name {
            $($(#[$fmeta])* pub $field : $ty),*
        }

        // SAFETY: `#[repr(C)]`, and every field is `ZeroCopySend` (asserted just below), which
        // is what iceoryx2's own derive establishes before it writes the same implementation.
        unsafe impl $crate::ZeroCopySend for $name {
            unsafe fn type_name() -> &'static str {
                concat!("agv::v", contract_version!(), "::", stringify!($name))
            }
        }

        const _: () = {
            const fn zero_copy_send<T: $crate::ZeroCopySend>() {}
            $(zero_copy_send::<$ty>();)*
        };
    };
}

/// Defines a `u8`-coded enumeration with lossless conversions.
macro_rules! code_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:expr),* $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value),*
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),*];

            /// The variant stored as `code`, or `None` for a code this version does not know.
            pub const fn from_code(code: u8) -> Option<Self> {
                match code {
                    $($value => Some($name::$variant),)*
                    _ => None,
                }
            }

            /// The code stored in shared memory.
            pub const fn code(self) -> u8 {
                self as u8
            }
        }
    };
}
