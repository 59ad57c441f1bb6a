//! The files a user names to sim-node (`--config`, `--arm`, a plant file): regular files of at
//! most [`MAX_CONFIG_FILE_BYTES`], read by the rules the gateway reads its files by
//! ([`canjoint_dynamics::small_file`]), so that a FIFO or `/dev/zero` is refused at once.

use std::path::Path;

use canjoint_dynamics::small_file::{SmallFileError, read_small_file};

/// Size of a configuration or arm file, at most, bytes (as the gateway's).
pub const MAX_CONFIG_FILE_BYTES: u64 = 1 << 20;

/// The text of the configuration or arm file at `path`.
pub fn read_config_file(path: &Path) -> Result<String, SmallFileError> {
    read_small_file(path, MAX_CONFIG_FILE_BYTES)
}
