//! Enums that travel as `u32` fields. The field stays a `u32` on the wire (any bit pattern in
//! shared memory is then a valid value); the enum converts with `TryFrom<u32>` / `From<Enum>`,
//! and the meta blocks' accessors return `Result`, so an unknown value is an error the reader
//! must handle, never a silent default.

/// A `u32` on the wire that is not a value of the enum it should carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownValue {
    /// The enum's name.
    pub type_name: &'static str,
    /// The value found.
    pub value: u32,
}

impl core::fmt::Display for UnknownValue {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "unknown {} value {}", self.type_name, self.value)
    }
}

impl std::error::Error for UnknownValue {}

/// Declares a `#[repr(u32)]` enum with `ALL`, `TryFrom<u32>` and `From<Enum> for u32`.
#[macro_export]
macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:expr ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(u32)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant = $value ),+
        }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];
        }

        impl ::core::convert::TryFrom<u32> for $name {
            type Error = $crate::wire_enum::UnknownValue;
            fn try_from(value: u32) -> Result<Self, Self::Error> {
                $( if value == $value { return Ok($name::$variant); } )+
                Err($crate::wire_enum::UnknownValue {
                    type_name: stringify!($name),
                    value,
                })
            }
        }

        impl ::core::convert::From<$name> for u32 {
            fn from(v: $name) -> u32 {
                v as u32
            }
        }
    };
}
