//! Helpers shared by the sweep test binaries (`mod common;` in each).

use std::path::PathBuf;

/// A fresh, empty folder of one test, removed when dropped unless the test
/// failed (kept to look at).
pub struct Scratch(PathBuf);

impl Scratch {
    /// `fmch-sweep-<prefix>-<pid>-<name>` in the temporary folder.
    pub fn new(prefix: &str, name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("fmch-sweep-{prefix}-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl std::ops::Deref for Scratch {
    type Target = PathBuf;
    fn deref(&self) -> &PathBuf {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}
