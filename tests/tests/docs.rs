//! The API documentation builds cleanly: `cargo doc --workspace --no-deps` with warnings
//! denied, so that a broken intra-doc link — a renamed item, a private one named from a
//! public doc, an ambiguous name — fails the tests instead of rendering as plain text. The
//! module docs teach the algorithm and cite the paper; their links are part of that.

use uplan_tests::cargo;

#[test]
fn the_api_docs_build_without_warnings() {
    let out = cargo(&["doc", "--workspace", "--no-deps"])
        .env("RUSTDOCFLAGS", "-D warnings")
        .output()
        .expect("run cargo doc");
    assert!(
        out.status.success(),
        "cargo doc reports problems:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
