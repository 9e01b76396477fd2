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

macro_rules! always {
    ($kind:ident: $($t:ty),+) => {
        $(impl Kind for $t {
            fn kind(&self) -> ErrorKind {
                ErrorKind::$kind
            }
        })+
    };
}

always!(Input: crate::grid::GridError, crate::mission::MissionError, crate::mission::GateError,
    crate::link::codec::CodecError, crate::request::RequestError, crate::daemon::ConfigError);
always!(Failure: std::io::Error, serde_json::Error, crate::render::RenderError, crate::cli::OutputError);
always!(Input: crate::cli::InputError);

impl Kind for crate::heuristic::HeuristicError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Unknown { .. } => ErrorKind::Input,
            Self::Failed { .. } => ErrorKind::Failure,
        }
    }
}

impl Kind for crate::search::SearchError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::BadThreshold(_) | Self::BadFocalW(_) => ErrorKind::Input,
            Self::Heuristic(e) => e.kind(),
        }
    }
}

impl Kind for crate::planner::PlanError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Heuristic(e) => e.kind(),
            Self::Search(e) => e.kind(),
            Self::Unchecked { .. } => ErrorKind::Failure,
        }
    }
}

impl Kind for crate::eval::EvalError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::NoMaps | Self::NoTask { .. } | Self::TaskFile { .. } => ErrorKind::Input,
            Self::Map(e) => e.kind(),
            Self::Heuristic(e) => e.kind(),
            Self::Search(e) => e.kind(),
        }
    }
}

impl Kind for crate::link::OpsError {
    fn kind(&self) -> ErrorKind {
        match self {
            // Refused before anything was sent: the request does not suit the list or the vehicle.
            Self::Codec(_) | Self::Unsupported(_) => ErrorKind::Input,
            _ => ErrorKind::Link,
        }
    }
}

impl Kind for crate::link::LinkError {
    fn kind(&self) -> ErrorKind {
        match self {
            // The address itself: a typo, a missing device.
            Self::Open { .. } => ErrorKind::Input,
            _ => ErrorKind::Link,
        }
    }
}

impl Kind for crate::link::UploadError {
    fn kind(&self) -> ErrorKind {
        if self.state.changed() {
            ErrorKind::VehicleChanged
        } else {
            self.cause.kind()
        }
    }
}

impl Kind for crate::daemon::DaemonError {
    fn kind(&self) -> ErrorKind {
        use crate::daemon::DaemonError as D;
        match self {
            D::Config(_) | D::Map(_) | D::Key(_) | D::Goal { .. } => ErrorKind::Input,
            D::Inbox(crate::daemon::inbox::OpenError::Locked { .. }) => ErrorKind::Input,
            _ => ErrorKind::Failure,
        }
    }
}
