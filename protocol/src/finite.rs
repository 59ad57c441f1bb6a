//! The NaN / infinity guard shared by every encoder.

use crate::error::ProtocolError;

/// `value` if it is finite, else [`ProtocolError::NotFinite`] naming `field`.
pub(crate) fn finite(field: &'static str, value: f32) -> Result<f32, ProtocolError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProtocolError::NotFinite { field, value })
    }
}
