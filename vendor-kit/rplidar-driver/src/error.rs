//! Errors of the protocol library.

use thiserror::Error;

use crate::protocol::Descriptor;

/// A malformed request, response or measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ProtocolError {
    /// A request payload that the command does not take, or longer than 8 bytes.
    #[error("command 0x{cmd:02X} cannot carry a {len}-byte payload")]
    Payload {
        /// Command code.
        cmd: u8,
        /// Payload length.
        len: usize,
    },
    /// A response descriptor without its `A5 5A` start.
    #[error("response descriptor starts with {0:02X} {1:02X}, not A5 5A")]
    DescriptorSync(u8, u8),
    /// A send mode other than single or multiple.
    #[error("response descriptor has send mode {0}")]
    SendMode(u8),
    /// The device answered a request with another response than expected.
    #[error("unexpected response descriptor {got:?}, expected {expected:?}")]
    UnexpectedDescriptor {
        /// What came.
        got: Descriptor,
        /// What the request asks for.
        expected: Descriptor,
    },
    /// A standard scan node whose start flag and inverse start flag are equal.
    #[error("scan node start flags inconsistent")]
    StartFlags,
    /// A standard scan node without its check bit.
    #[error("scan node check bit missing")]
    CheckBit,
    /// An angle of a full turn or more.
    #[error("angle {0} (q6) is a full turn or more")]
    Angle(u32),
    /// An express capsule without its sync nibbles.
    #[error("express capsule sync nibbles {0:02X} {1:02X}, not A_ 5_")]
    CapsuleSync(u8, u8),
    /// An express capsule whose checksum does not match.
    #[error("express capsule checksum {actual:02X}, expected {expected:02X}")]
    Checksum {
        /// Checksum the capsule carries.
        expected: u8,
        /// Checksum of its bytes.
        actual: u8,
    },
}

/// A configuration value out of range (the message names the field).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct ConfigError(pub String);
