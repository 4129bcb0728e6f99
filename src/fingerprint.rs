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

#[cfg(test)]
mod tests {
    #[test]
    fn the_fingerprint_is_sixteen_hex_digits() {
        assert_eq!(super::CODE_HASH.len(), 16);
        assert!(super::CODE_HASH.chars().all(|c| c.is_ascii_hexdigit()));
    }
}
