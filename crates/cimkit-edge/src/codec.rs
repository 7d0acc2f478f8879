//! UPER encoding of `EdgeMessage`, and the checks a receiver makes before trusting a message:
//! its size, its version (the first byte, so a message of another version is refused before
//! anything else is read), that it decodes, and that no bytes follow it.

use rasn::uper;

use crate::messages::{EdgeMessage, PROTOCOL_VERSION};

/// No message of this module is larger (255 perceived objects with covariance are about 9 KB):
/// anything bigger is refused unread.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024;

/// Why a message was refused. Every kind is a dropped message to count, never a crash.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    #[error("empty message")]
    Empty,
    #[error("message of {size} bytes is over the limit of {MAX_MESSAGE_BYTES}")]
    Oversized { size: usize },
    #[error("protocol version {found} is not read here (this cimkit reads version {PROTOCOL_VERSION})")]
    UnknownVersion { found: u8 },
    #[error("not a cimkit edge message (garbage or truncated): {0}")]
    Malformed(String),
    #[error("{extra} bytes beyond the message's encoding")]
    TrailingBytes { extra: usize },
    #[error("cannot encode: {0}")]
    Unencodable(String),
}

impl MessageError {
    /// A short name for counting dropped messages by reason.
    pub fn reason(&self) -> &'static str {
        match self {
            MessageError::Empty => "empty",
            MessageError::Oversized { .. } => "oversized",
            MessageError::UnknownVersion { .. } => "unknown_version",
            MessageError::Malformed(_) => "malformed",
            MessageError::TrailingBytes { .. } => "trailing_bytes",
            MessageError::Unencodable(_) => "unencodable",
        }
    }
}

/// The message's UPER bytes; values outside the module's constraints cannot be encoded.
pub fn encode(message: &EdgeMessage) -> Result<Vec<u8>, MessageError> {
    if message.version.0 != PROTOCOL_VERSION {
        return Err(MessageError::Unencodable(format!(
            "version {} (this cimkit writes version {PROTOCOL_VERSION})",
            message.version.0
        )));
    }
    let bytes = uper::encode(message).map_err(|e| MessageError::Unencodable(e.to_string()))?;
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(MessageError::Oversized { size: bytes.len() });
    }
    Ok(bytes)
}

/// A received message, checked: size, version, decoding, no trailing bytes.
pub fn decode(bytes: &[u8]) -> Result<EdgeMessage, MessageError> {
    let Some(&version) = bytes.first() else { return Err(MessageError::Empty) };
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(MessageError::Oversized { size: bytes.len() });
    }
    // UPER writes INTEGER (0..255) as the first 8 bits.
    if version != PROTOCOL_VERSION {
        return Err(MessageError::UnknownVersion { found: version });
    }
    let (message, rest) =
        uper::decode_with_remainder::<EdgeMessage>(bytes).map_err(|e| MessageError::Malformed(e.to_string()))?;
    // UPER pads the last byte: anything after it is not part of the message.
    if !rest.is_empty() {
        return Err(MessageError::TrailingBytes { extra: rest.len() });
    }
    Ok(message)
}
