//! Standard output that cannot lose what it prints without saying so. [`outln!`] and
//! [`out!`] replace `println!` and `print!`, which panic when a write fails (a full disk, a
//! closed pipe); `main.rs` declares this module first, so both are in scope everywhere in the
//! crate. Each line is written and flushed at once; the first failure is kept, later
//! output is skipped, and `main` turns it into exit code 1 after the command has finished
//! (a run's safe stop comes first). A standard output that is closed when the gateway starts
//! is refused before anything else happens: the next file or socket opened would take its
//! descriptor and receive the output.

use std::fmt;
use std::io::Write;
use std::sync::OnceLock;

static FAILURE: OnceLock<String> = OnceLock::new();

/// Prints a line to standard output (see the module docs).
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::output::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Prints to standard output without a newline (see the module docs).
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::output::write(format_args!($($arg)*))
    };
}

/// Writes and flushes `text`, unless an earlier write failed.
pub fn write(text: fmt::Arguments<'_>) {
    if FAILURE.get().is_some() {
        return;
    }
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout.write_fmt(text).and_then(|()| stdout.flush()) {
        let _ = FAILURE.set(format!("cannot write to standard output: {e}"));
    }
}

/// The first failed write, if any.
pub fn failure() -> Option<&'static str> {
    FAILURE.get().map(String::as_str)
}

/// Refuses a standard output that was closed when the gateway started. The Rust runtime
/// gives a closed descriptor 0, 1 or 2 `/dev/null`, opened for reading and writing, before
/// `main`; a shell's `> /dev/null` opens it for writing only. So descriptor 1 on `/dev/null`
/// read-write means the output was closed, and everything printed would be lost.
pub fn check_standard_output() -> Result<(), String> {
    use std::os::unix::fs::FileTypeExt;
    // SAFETY: F_GETFL only reads the descriptor's flags.
    let flags = unsafe { libc::fcntl(1, libc::F_GETFL) };
    let read_write = flags != -1 && flags & libc::O_ACCMODE == libc::O_RDWR;
    let on_null = std::fs::metadata("/proc/self/fd/1")
        .is_ok_and(|m| m.file_type().is_char_device())
        && std::fs::read_link("/proc/self/fd/1")
            .is_ok_and(|p| p == std::path::Path::new("/dev/null"));
    if flags == -1 || (read_write && on_null) {
        return Err(
            "standard output is closed: what the command prints would be lost (redirect it to /dev/null to discard it)"
                .into(),
        );
    }
    Ok(())
}
