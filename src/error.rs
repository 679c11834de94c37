//! The library's error type: a kind (which decides the process exit code) and a message that
//! already names the file and says what to do.

use std::fmt;
use std::path::Path;

/// What went wrong, by who can fix it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Bad command-line arguments or a bad scene file (exit code 2).
    Usage,
    /// An input data file is missing, unreadable or malformed (exit code 3).
    Input,
    /// Rendering or writing output failed (exit code 1).
    Output,
    /// Stopped by a signal (SIGINT, SIGTERM) after finishing the frames in flight
    /// (exit code 128 + the signal number: 130, 143).
    Interrupted { signal: u8 },
}

impl ErrorKind {
    pub fn exit_code(self) -> u8 {
        match self {
            ErrorKind::Output => 1,
            ErrorKind::Usage => 2,
            ErrorKind::Input => 3,
            ErrorKind::Interrupted { signal } => 128u8.saturating_add(signal),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Error {
    pub kind: ErrorKind,
    pub message: String,
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn usage(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::Usage,
            message: message.into(),
        }
    }

    /// A problem with the input file at `path`.
    pub fn input(path: &Path, message: impl fmt::Display) -> Self {
        Error {
            kind: ErrorKind::Input,
            message: format!("{}: {message}", path.display()),
        }
    }

    /// A problem writing the output file at `path`.
    pub fn output(path: &Path, message: impl fmt::Display) -> Self {
        Error {
            kind: ErrorKind::Output,
            message: format!("{}: {message}", path.display()),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Error {}
