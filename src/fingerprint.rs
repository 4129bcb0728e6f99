//! What produced a stored result: the castaway version and the *code
//! fingerprint*, a hash of every source file, built-in solver file and the
//! dependency lock computed at build time (`build.rs`). Sweep and compare
//! manifests carry both, and a folder's rows are resumed or merged only by a
//! build with the same pair (the git commit, when there is one, is recorded in
//! the reports' environment table for provenance: a commit that changes no
//! source leaves the fingerprint, and so the rows, valid).

/// The code fingerprint of this build (16 hex digits).
pub const CODE_HASH: &str = env!("CASTAWAY_CODE_HASH");

/// The castaway version of this build.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The code fingerprint, for manifests.
pub fn code_hash() -> String {
    CODE_HASH.to_string()
}

/// A 64-bit FNV-1a hash (16 hex digits) of the files under `entries`
/// (files or folders, relative to `base`, or absolute), like the code
/// fingerprint of `build.rs`: each file's path (as written, then `/` and the
/// path inside a folder), a NUL, its length and its bytes, in path order.
/// Hidden entries (`.name`), `__pycache__` folders and `*.pyc` files are
/// skipped, since interpreters write them when they run the code.
///
/// # Errors
/// The first entry that does not exist or cannot be read, named.
pub fn hash_paths(base: &std::path::Path, entries: &[String]) -> Result<String, String> {
    let mut files: Vec<(String, std::path::PathBuf)> = Vec::new();
    for e in entries {
        let path = base.join(e);
        if !path.exists() {
            return Err(format!("`{e}` does not exist"));
        }
        collect(&path, e.trim_end_matches('/').to_string(), &mut files)
            .map_err(|err| format!("`{e}`: {err}"))?;
    }
    files.sort();
    files.dedup();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (label, path) in &files {
        let data = std::fs::read(path).map_err(|err| format!("`{label}`: {err}"))?;
        eat(label.as_bytes());
        eat(&[0]);
        eat(&(data.len() as u64).to_le_bytes());
        eat(&data);
    }
    Ok(format!("{h:016x}"))
}

fn collect(
    path: &std::path::Path,
    label: String,
    out: &mut Vec<(String, std::path::PathBuf)>,
) -> std::io::Result<()> {
    if !path.is_dir() {
        out.push((label, path.to_path_buf()));
        return Ok(());
    }
    for entry in std::fs::read_dir(path)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name == "__pycache__" || name.ends_with(".pyc") {
            continue;
        }
        collect(&entry.path(), format!("{label}/{name}"), out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_fingerprint_is_sixteen_hex_digits() {
        assert_eq!(super::CODE_HASH.len(), 16);
        assert!(super::CODE_HASH.chars().all(|c| c.is_ascii_hexdigit()));
    }

    #[test]
    fn planner_files_hash_by_content_not_by_bytecode() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir_all(d.join("p/__pycache__")).unwrap();
        std::fs::write(d.join("p/a.py"), "print(1)").unwrap();
        let h = |entries: &[&str]| {
            let e: Vec<String> = entries.iter().map(|s| s.to_string()).collect();
            super::hash_paths(d, &e)
        };
        let first = h(&["p"]).unwrap();
        std::fs::write(d.join("p/__pycache__/a.pyc"), "junk").unwrap();
        std::fs::write(d.join("p/.hidden"), "junk").unwrap();
        assert_eq!(h(&["p"]).unwrap(), first);
        assert_eq!(h(&["p/"]).unwrap(), first);
        std::fs::write(d.join("p/a.py"), "print(2)").unwrap();
        assert_ne!(h(&["p"]).unwrap(), first);
        // The path is hashed with the bytes: the same code under another name differs.
        assert_eq!(h(&["p/a.py"]).unwrap(), h(&["p"]).unwrap());
        std::fs::write(d.join("q.py"), "print(2)").unwrap();
        assert_ne!(h(&["q.py"]).unwrap(), h(&["p/a.py"]).unwrap());
        assert!(h(&["missing.py"]).unwrap_err().contains("missing.py"));
        assert_eq!(h(&[]).unwrap().len(), 16);
    }
}
