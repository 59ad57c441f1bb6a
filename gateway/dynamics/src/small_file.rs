//! Reading a small text file that a user names (a configuration, a URDF, an endpoint list)
//! without hanging or exhausting memory on a wrong path: it must be a regular file (a FIFO
//! would wait for a writer, a device such as `/dev/zero` never ends), and no more than a
//! bounded number of bytes is read.
//!
//! It lives here, in the lowest crate that both the gateway and the simulator depend on, so
//! that every such file is read by the same rules.
//!
//! ```
//! use canjoint_dynamics::small_file::{SmallFileError, read_small_file};
//!
//! let err = read_small_file(std::path::Path::new("/dev/zero"), 1024).unwrap_err();
//! assert!(matches!(err, SmallFileError::NotRegular));
//! assert_eq!(err.to_string(), "not a regular file");
//! ```

use std::fs::File;
use std::io::Read;
use std::path::Path;

/// Why a small file was not read. The message is the reason alone, for the caller to wrap
/// with the path and what the file is.
#[derive(Debug, thiserror::Error)]
pub enum SmallFileError {
    /// A directory, FIFO, socket or device.
    #[error("not a regular file")]
    NotRegular,
    /// Larger than the caller's cap.
    #[error("{len_bytes} bytes, more than the {max_bytes} such a file has at most")]
    TooLarge {
        /// Its size, bytes (for a file that grew while it was read: what had been read).
        len_bytes: u64,
        /// The cap, bytes.
        max_bytes: u64,
    },
    /// It could not be opened or read, or is not UTF-8.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// The text of `path`, a regular file of at most `max_bytes`.
pub fn read_small_file(path: &Path, max_bytes: u64) -> Result<String, SmallFileError> {
    // Look before opening: opening a FIFO would wait for a writer.
    let len_bytes = regular_len(&std::fs::metadata(path)?)?;
    if len_bytes > max_bytes {
        return Err(SmallFileError::TooLarge {
            len_bytes,
            max_bytes,
        });
    }
    let file = File::open(path)?;
    // And again on what was opened, should the path have been replaced meanwhile.
    regular_len(&file.metadata()?)?;
    let mut text = String::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_string(&mut text)?;
    let read_bytes = text.len() as u64;
    if read_bytes > max_bytes {
        return Err(SmallFileError::TooLarge {
            len_bytes: read_bytes,
            max_bytes,
        });
    }
    Ok(text)
}

fn regular_len(meta: &std::fs::Metadata) -> Result<u64, SmallFileError> {
    if meta.is_file() {
        Ok(meta.len())
    } else {
        Err(SmallFileError::NotRegular)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_small_regular_files_are_read() {
        let dir = std::env::temp_dir().join(format!("canjoint-small-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.toml");
        std::fs::write(&path, "x = 1\n").unwrap();
        assert_eq!(read_small_file(&path, 100).unwrap(), "x = 1\n");
        assert_eq!(read_small_file(&path, 6).unwrap(), "x = 1\n");
        let e = read_small_file(&path, 3).unwrap_err().to_string();
        assert_eq!(e, "6 bytes, more than the 3 such a file has at most");
        assert!(matches!(
            read_small_file(&dir, 100),
            Err(SmallFileError::NotRegular)
        ));
        assert!(matches!(
            read_small_file(Path::new("/dev/zero"), 100),
            Err(SmallFileError::NotRegular)
        ));
        assert!(matches!(
            read_small_file(&dir.join("missing.toml"), 100),
            Err(SmallFileError::Io(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
