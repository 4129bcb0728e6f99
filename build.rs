//! Computes the code fingerprint of this build: a 64-bit FNV-1a hash of every
//! file that decides a result (the library and binary sources, the built-in
//! solver files compiled in, Cargo.toml and Cargo.lock), in path order. A
//! stored row is reused only by a build with the same fingerprint
//! (`castaway::fingerprint`).

use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    let mut paths = Vec::new();
    for dir in ["src", "solvers"] {
        files(&root.join(dir), &mut paths);
        println!("cargo:rerun-if-changed={dir}");
    }
    for f in ["Cargo.toml", "Cargo.lock"] {
        paths.push(root.join(f));
        println!("cargo:rerun-if-changed={f}");
    }
    let mut rel: Vec<(String, PathBuf)> = paths
        .into_iter()
        .filter_map(|p| {
            let r = p
                .strip_prefix(&root)
                .ok()?
                .to_string_lossy()
                .replace('\\', "/");
            Some((r, p))
        })
        .collect();
    rel.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (r, p) in &rel {
        let Ok(data) = std::fs::read(p) else { continue };
        eat(r.as_bytes());
        eat(&[0]);
        eat(&(data.len() as u64).to_le_bytes());
        eat(&data);
    }
    println!("cargo:rustc-env=CASTAWAY_CODE_HASH={h:016x}");
}
