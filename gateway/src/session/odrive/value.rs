//! Endpoint values as SDO carries them: four little-endian bytes (RxSdo/TxSdo bytes 4–7),
//! of which a narrower type uses the first. A [`ValueType`] turns them into JSON (backups,
//! `--json`) and text (the CLI) and back, refusing a value that its type cannot hold.
//!
//! ```
//! use canjoint_gateway::session::ValueType;
//!
//! let float = ValueType::of("float").unwrap();
//! assert_eq!(float.parse("-1.5").unwrap(), (-1.5f32).to_bits());
//! assert_eq!(float.to_json(0.25f32.to_bits()), serde_json::json!(0.25));
//! assert!(ValueType::of("uint8").unwrap().parse("300").is_err());
//! assert!(ValueType::of("uint64").is_none()); // wider than an SDO value
//! ```

use serde_json::Value;

/// Why a value is not one of its endpoint's type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ValueError {
    /// Text that is not `true`/`false` (or 1/0) for a bool.
    #[error("{text:?} is not a bool (true or false)")]
    NotABool {
        /// The text.
        text: String,
    },
    /// Text that is not a number, for a float.
    #[error("{text:?} is not a number")]
    NotANumber {
        /// The text.
        text: String,
    },
    /// Text that is not a decimal integer, for an integer type.
    #[error("{text:?} is not an integer")]
    NotAnInteger {
        /// The text.
        text: String,
    },
    /// A JSON number with a fraction (or beyond 64 bits), for an integer type.
    #[error("{number} is not an integer")]
    FractionalNumber {
        /// The number as JSON writes it.
        number: serde_json::Number,
    },
    /// A JSON value of another kind than the type's.
    #[error("{value} is not a {type_name}")]
    WrongKind {
        /// The value.
        value: Value,
        /// The endpoint type.
        type_name: &'static str,
    },
    /// An integer outside its type's range.
    #[error("{value} is out of range for {type_name} ({lo}..={hi})")]
    OutOfRange {
        /// The value.
        value: i64,
        /// The endpoint type.
        type_name: &'static str,
        /// Its smallest value.
        lo: i64,
        /// Its largest.
        hi: i64,
    },
    /// A finite number beyond a float's range.
    #[error("{} is out of range for float", canjoint_protocol::Shortest(*.value))]
    FloatOutOfRange {
        /// The value.
        value: f64,
    },
}

/// The endpoint types whose values fit an SDO frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueType {
    /// `bool`: 0 or 1 in the first byte.
    Bool,
    /// `uint8`.
    U8,
    /// `int8`.
    I8,
    /// `uint16`.
    U16,
    /// `int16`.
    I16,
    /// `uint32`.
    U32,
    /// `int32`.
    I32,
    /// `float` (IEEE 754 single).
    Float,
}

impl ValueType {
    /// The type an endpoint file names `kind`; `None` for functions, references and 64-bit
    /// values, which an SDO frame cannot carry.
    pub fn of(kind: &str) -> Option<Self> {
        Some(match kind {
            "bool" => ValueType::Bool,
            "uint8" => ValueType::U8,
            "int8" => ValueType::I8,
            "uint16" => ValueType::U16,
            "int16" => ValueType::I16,
            "uint32" => ValueType::U32,
            "int32" => ValueType::I32,
            "float" => ValueType::Float,
            _ => return None,
        })
    }

    /// The integer range of an integer type.
    fn range(self) -> Option<(i64, i64)> {
        Some(match self {
            ValueType::Bool => (0, 1),
            ValueType::U8 => (0, u8::MAX.into()),
            ValueType::I8 => (i8::MIN.into(), i8::MAX.into()),
            ValueType::U16 => (0, u16::MAX.into()),
            ValueType::I16 => (i16::MIN.into(), i16::MAX.into()),
            ValueType::U32 => (0, u32::MAX.into()),
            ValueType::I32 => (i32::MIN.into(), i32::MAX.into()),
            ValueType::Float => return None,
        })
    }

    /// The value of the raw SDO bytes, as an integer (not for floats).
    fn integer(self, raw: u32) -> i64 {
        match self {
            ValueType::Bool => i64::from(raw & 0xFF != 0),
            ValueType::U8 => i64::from(raw as u8),
            ValueType::I8 => i64::from(raw as u8 as i8),
            ValueType::U16 => i64::from(raw as u16),
            ValueType::I16 => i64::from(raw as u16 as i16),
            ValueType::U32 => i64::from(raw),
            ValueType::I32 | ValueType::Float => i64::from(raw as i32),
        }
    }

    /// The value as JSON: a bool, an integer, or a number (a float that is not finite as
    /// the string `"NaN"`, `"inf"` or `"-inf"`, which JSON has no number for).
    pub fn to_json(self, raw: u32) -> Value {
        match self {
            ValueType::Bool => Value::Bool(raw & 0xFF != 0),
            ValueType::Float => {
                let x = f32::from_bits(raw);
                // The shortest text that reads back as the same f32, as an f64.
                match format!("{x}")
                    .parse::<f64>()
                    .ok()
                    .and_then(serde_json::Number::from_f64)
                {
                    Some(n) => Value::Number(n),
                    None => Value::String(non_finite_name(x).into()),
                }
            }
            _ => Value::from(self.integer(raw)),
        }
    }

    /// The value as the CLI prints it.
    pub fn show(self, raw: u32) -> String {
        match self.to_json(raw) {
            Value::String(s) => s,
            v => v.to_string(),
        }
    }

    /// The raw SDO value of a JSON value (as [`Self::to_json`] writes them; integers also as
    /// 0/1 for a bool), or why it cannot be one.
    pub fn from_json(self, value: &Value) -> Result<u32, ValueError> {
        match (self, value) {
            (ValueType::Bool, Value::Bool(b)) => Ok(u32::from(*b)),
            (_, Value::String(s)) if self == ValueType::Float => self.parse(s),
            (ValueType::Float, Value::Number(n)) => float_raw(n.as_f64().unwrap_or(f64::NAN)),
            (_, Value::Number(n)) => match n.as_i64() {
                Some(i) => self.integer_raw(i),
                None => Err(ValueError::FractionalNumber { number: n.clone() }),
            },
            (_, other) => Err(ValueError::WrongKind {
                value: other.clone(),
                type_name: self.name(),
            }),
        }
    }

    /// The raw SDO value of text: `true`/`false` (or 1/0) for a bool, a decimal integer, a
    /// float (also `nan`, `inf`, `-inf`).
    pub fn parse(self, text: &str) -> Result<u32, ValueError> {
        let t = text.trim();
        match self {
            ValueType::Bool => match t.to_ascii_lowercase().as_str() {
                "true" | "1" => Ok(1),
                "false" | "0" => Ok(0),
                _ => Err(ValueError::NotABool { text: text.into() }),
            },
            ValueType::Float => match t.parse::<f64>() {
                Ok(x) if x.is_finite() => float_raw(x),
                Ok(x) => Ok((x as f32).to_bits()),
                Err(_) => Err(ValueError::NotANumber { text: text.into() }),
            },
            _ => match t.parse::<i64>() {
                Ok(i) => self.integer_raw(i),
                Err(_) => Err(ValueError::NotAnInteger { text: text.into() }),
            },
        }
    }

    fn integer_raw(self, i: i64) -> Result<u32, ValueError> {
        let (lo, hi) = self.range().expect("an integer type");
        if !(lo..=hi).contains(&i) {
            return Err(ValueError::OutOfRange {
                value: i,
                type_name: self.name(),
                lo,
                hi,
            });
        }
        // Two's complement in the type's width, then zero-extended to the four bytes.
        let bits = match self {
            ValueType::Bool | ValueType::U8 | ValueType::I8 => 0xFF,
            ValueType::U16 | ValueType::I16 => 0xFFFF,
            _ => u32::MAX,
        };
        Ok((i as u32) & bits)
    }

    /// The type's name in the endpoint file.
    pub fn name(self) -> &'static str {
        match self {
            ValueType::Bool => "bool",
            ValueType::U8 => "uint8",
            ValueType::I8 => "int8",
            ValueType::U16 => "uint16",
            ValueType::I16 => "int16",
            ValueType::U32 => "uint32",
            ValueType::I32 => "int32",
            ValueType::Float => "float",
        }
    }

    /// Whether two raw values are the same value of this type (the bytes the type does not
    /// use are not compared; NaN equals NaN).
    pub fn same(self, a: u32, b: u32) -> bool {
        match self {
            ValueType::Float => {
                let (x, y) = (f32::from_bits(a), f32::from_bits(b));
                x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())
            }
            _ => self.integer(a) == self.integer(b),
        }
    }
}

fn float_raw(x: f64) -> Result<u32, ValueError> {
    if x.is_finite() && x.abs() > f64::from(f32::MAX) {
        return Err(ValueError::FloatOutOfRange { value: x });
    }
    Ok((x as f32).to_bits())
}

fn non_finite_name(x: f32) -> &'static str {
    if x.is_nan() {
        "NaN"
    } else if x > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_type_round_trips_through_json_and_text() {
        let cases = [
            (ValueType::Bool, json!(true), "true"),
            (ValueType::U8, json!(250), "250"),
            (ValueType::I8, json!(-100), "-100"),
            (ValueType::U16, json!(65535), "65535"),
            (ValueType::I16, json!(-32768), "-32768"),
            (ValueType::U32, json!(4_000_000_000u32), "4000000000"),
            (ValueType::I32, json!(-7), "-7"),
            (ValueType::Float, json!(0.1), "0.1"),
        ];
        for (t, j, text) in cases {
            let raw = t.from_json(&j).unwrap();
            assert_eq!(t.parse(text).unwrap(), raw, "{t:?}");
            assert_eq!(t.to_json(raw), j, "{t:?}");
            assert_eq!(t.show(raw), text, "{t:?}");
        }
        assert_eq!(ValueType::I16.parse("-2").unwrap(), 0xFFFE);
        assert_eq!(ValueType::Float.parse("0.1").unwrap(), 0.1f32.to_bits());
    }

    #[test]
    fn values_a_type_cannot_hold_are_named() {
        let err = ValueType::U8.parse("256").unwrap_err();
        assert!(matches!(err, ValueError::OutOfRange { value: 256, .. }));
        let err = err.to_string();
        assert!(err.contains("256") && err.contains("uint8"), "{err}");
        let err = ValueType::I32.parse("1.5").unwrap_err();
        assert!(matches!(err, ValueError::NotAnInteger { .. }));
        assert!(err.to_string().contains("1.5"));
        let err = ValueType::Bool.parse("yes").unwrap_err();
        assert!(matches!(err, ValueError::NotABool { .. }));
        assert!(err.to_string().contains("yes"));
        let err = ValueType::Float.parse("1e39").unwrap_err();
        assert_eq!(err.to_string(), "1e39 is out of range for float");
        assert!(ValueType::U32.from_json(&json!("7")).is_err());
        assert!(ValueType::Float.from_json(&json!(true)).is_err());
    }

    #[test]
    fn non_finite_floats_are_strings_and_nan_equals_nan() {
        for (x, s) in [
            (f32::NAN, "NaN"),
            (f32::INFINITY, "inf"),
            (f32::NEG_INFINITY, "-inf"),
        ] {
            let j = ValueType::Float.to_json(x.to_bits());
            assert_eq!(j, json!(s));
            let back = ValueType::Float.from_json(&j).unwrap();
            assert!(ValueType::Float.same(back, x.to_bits()));
        }
        assert!(!ValueType::Float.same(1.0f32.to_bits(), 1.5f32.to_bits()));
        // Bytes a narrow type does not use are not compared.
        assert!(ValueType::U8.same(0x0000_0005, 0xABCD_EF05));
    }
}
