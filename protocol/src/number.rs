//! Numbers as a person reads them and a program parses them back: the shortest digits that
//! read back as the same `f64`, positional for everyday magnitudes, scientific beyond them.
//! Rust's `{}` alone writes `1e300` as 301 digits and `4.4e-300` as a zero, a point and
//! three hundred more digits.
//!
//! ```
//! use canjoint_protocol::Shortest;
//!
//! assert_eq!(Shortest(0.25).to_string(), "0.25");
//! assert_eq!(Shortest(1e300).to_string(), "1e300");
//! assert_eq!(Shortest(4.4e-300).to_string(), "4.4e-300");
//! assert_eq!(Shortest(-0.0).to_string(), "-0");
//! ```

use std::fmt;

/// Magnitudes written positionally: from here up to [`POSITIONAL_BELOW`].
const POSITIONAL_FROM: f64 = 1e-4;
/// Magnitudes from here on are written in scientific notation.
const POSITIONAL_BELOW: f64 = 1e15;

/// An `f64` that displays in its shortest round-trip form (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shortest(pub f64);

impl fmt::Display for Shortest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        let magnitude = x.abs();
        if x == 0.0 || !x.is_finite() || (POSITIONAL_FROM..POSITIONAL_BELOW).contains(&magnitude) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_reads_back_as_the_same_number_and_stays_short() {
        for x in [
            0.0,
            1.0,
            -2.5,
            1e-4,
            9.99e-5,
            123456.789,
            1e15,
            1e-300,
            4.4e-300,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            0.1 + 0.2,
        ] {
            let text = Shortest(x).to_string();
            assert_eq!(text.parse::<f64>().unwrap(), x, "{text}");
            assert!(text.len() <= 24, "{x}: {text}");
        }
        assert_eq!(Shortest(f64::NAN).to_string(), "NaN");
        assert_eq!(Shortest(f64::INFINITY).to_string(), "inf");
    }
}
