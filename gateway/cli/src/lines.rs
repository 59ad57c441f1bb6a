//! Reading input line by line with a bound on each line, so that no input, however long its
//! lines, is held whole in memory (`serve`'s commands, `decode`'s candump lines).

use std::io::{self, BufRead, Read};

/// What [`read_line`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Line {
    /// The end of the input.
    End,
    /// A line, in the buffer (with its newline, if it had one).
    Whole,
    /// A line longer than the bound: skipped to its end, nothing kept.
    TooLong,
}

/// Reads the next line into `raw` (cleared first), at most `max_bytes` of it.
pub fn read_line(input: &mut impl BufRead, raw: &mut Vec<u8>, max_bytes: u64) -> io::Result<Line> {
    raw.clear();
    if input.take(max_bytes).read_until(b'\n', raw)? == 0 {
        return Ok(Line::End);
    }
    if raw.last() == Some(&b'\n') || (raw.len() as u64) < max_bytes {
        return Ok(Line::Whole);
    }
    // Skip the rest of the over-long line, a slice at a time.
    loop {
        raw.clear();
        let n = input.take(max_bytes).read_until(b'\n', raw)?;
        if n == 0 || raw.last() == Some(&b'\n') {
            raw.clear();
            return Ok(Line::TooLong);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_line_is_skipped_whole_and_the_next_one_read() {
        let text = format!("short\n{}\nnext\nlast", "x".repeat(100));
        let mut input = io::Cursor::new(text.into_bytes());
        let mut raw = Vec::new();
        assert_eq!(read_line(&mut input, &mut raw, 16).unwrap(), Line::Whole);
        assert_eq!(raw, b"short\n");
        assert_eq!(read_line(&mut input, &mut raw, 16).unwrap(), Line::TooLong);
        assert!(raw.is_empty());
        assert_eq!(read_line(&mut input, &mut raw, 16).unwrap(), Line::Whole);
        assert_eq!(raw, b"next\n");
        assert_eq!(read_line(&mut input, &mut raw, 16).unwrap(), Line::Whole);
        assert_eq!(raw, b"last");
        assert_eq!(read_line(&mut input, &mut raw, 16).unwrap(), Line::End);
    }
}
