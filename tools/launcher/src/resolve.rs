//! Finding a process's binary: a path as given, else beside the launcher's own binary, else PATH.

use std::path::{Path, PathBuf};

pub fn resolve(command: &str, bin_dir: &Path) -> Option<PathBuf> {
    if command.contains('/') {
        let p = PathBuf::from(command);
        return p.is_file().then_some(p);
    }
    let beside = bin_dir.join(command);
    if beside.is_file() {
        return Some(beside);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(command))
            .find(|p| p.is_file())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_on_path_and_rejects_missing() {
        assert!(resolve("sh", Path::new("/nonexistent")).is_some());
        assert!(resolve("regrasp-no-such-binary", Path::new("/nonexistent")).is_none());
        assert!(resolve("/bin/sh", Path::new("/x")).is_some());
    }
}
