//! What kind of failure an error is, decided by the module that raises it.
//! The command line turns the kind into its exit code (see the README's
//! table); nothing downcasts a chain of causes to guess.

/// The kinds of failure, one exit code each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The input is at fault: a file, a field, a flag, a cell, an address
    /// that cannot be opened, a configuration (exit 2).
    Input,
    /// The link or the autopilot failed and the vehicle holds what it held
    /// before (exit 4).
    Link,
    /// Something failed after the autopilot accepted a change (exit 5).
    VehicleChanged,
    /// Anything else: a full disk, a crashed model (exit 1).
    Failure,
}

/// An error that knows its kind.
pub trait Kind {
    /// This error's kind.
    fn kind(&self) -> ErrorKind;
}

/// `always_kind!(Input: SomeError, OtherError)`: errors that are always of one kind.
/// Each module invokes it beside its own error types.
#[macro_export]
macro_rules! always_kind {
    ($kind:ident: $($t:ty),+) => {
        $(impl $crate::error::Kind for $t {
            fn kind(&self) -> $crate::error::ErrorKind {
                $crate::error::ErrorKind::$kind
            }
        })+
    };
}
pub use always_kind;

always_kind!(Failure: std::io::Error, serde_json::Error);
