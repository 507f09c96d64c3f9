//! The TraCI client's error type: what went wrong, with SUMO's own words where it gave any.

use std::time::Duration;

use super::codec::DecodeError;

#[derive(Debug, thiserror::Error)]
pub enum TraciError {
    #[error("TraCI I/O error while {context}: {error}")]
    Io {
        context: &'static str,
        error: std::io::Error,
    },
    #[error("SUMO did not answer within {after:?} while {context} (is it hanging?)")]
    Timeout {
        context: &'static str,
        after: Duration,
    },
    #[error("SUMO closed the TraCI connection (did the sumo process exit?)")]
    Closed,
    #[error("malformed reply from SUMO: {0}")]
    Decode(#[from] DecodeError),
    #[error("SUMO rejected command 0x{command:02x}: {message}")]
    Sumo { command: u8, message: String },
    #[error("SUMO does not implement command 0x{command:02x}: {message}")]
    NotImplemented { command: u8, message: String },
    #[error("TraCI protocol violation: {0}")]
    Protocol(String),
    #[error("unexpected value for {what}: expected {expected}, got {got}")]
    UnexpectedType {
        what: String,
        expected: &'static str,
        got: String,
    },
    #[error(
        "SUMO {sumo} speaks TraCI API {api}, older than the oldest supported ({min}); \
         install SUMO >= 1.9 (the pinned eclipse-sumo==1.28.0 works)"
    )]
    UnsupportedVersion { api: i32, sumo: String, min: i32 },
    #[error("reply of {len} bytes exceeds the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
}

pub type Result<T> = std::result::Result<T, TraciError>;
