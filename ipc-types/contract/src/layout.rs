//! Compile-time layout assertions for the shared-memory samples.

/// Asserts at compile time the size, the alignment and the offsets of named fields of a
/// `#[repr(C)]` type. A reordered, resized or inserted field fails the build with error
/// E0080 (evaluation of a constant failed), naming the broken assertion.
///
/// ```
/// #[repr(C)]
/// struct Pair { a: u64, b: u32, c: u32 }
/// agv_ipc_types::assert_layout!(Pair, size = 16, align = 8, { a: 0, b: 8, c: 12 });
/// ```
///
/// The same assertion on a type with two fields swapped does not compile:
///
/// ```compile_fail,E0080
/// #[repr(C)]
/// struct Pair { a: u64, c: u32, b: u32 }
/// agv_ipc_types::assert_layout!(Pair, size = 16, align = 8, { a: 0, b: 8, c: 12 });
/// ```
#[macro_export]
macro_rules! assert_layout {
    ($ty:ty, size = $size:expr, align = $align:expr, { $($field:ident : $off:expr),* $(,)? }) => {
        const _: () = {
            assert!(
                ::core::mem::size_of::<$ty>() == $size,
                concat!("layout of ", stringify!($ty), ": size changed")
            );
            assert!(
                ::core::mem::align_of::<$ty>() == $align,
                concat!("layout of ", stringify!($ty), ": alignment changed")
            );
            $(
                assert!(
                    ::core::mem::offset_of!($ty, $field) == $off,
                    concat!("layout of ", stringify!($ty), ": offset of `", stringify!($field), "` changed")
                );
            )*
        };
    };
}
