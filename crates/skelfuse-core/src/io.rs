//! Writing files so that a reader never sees a partial one.

use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` through `path.tmp` and a rename: an interrupted or failed write
/// leaves any previous file at `path` as it was. The error is the failing step's, for the
/// caller to name the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}
