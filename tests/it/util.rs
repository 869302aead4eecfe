//! The bottom layer's utilities, on the errors of the layers above.

use fitmirror::util::error_chain::ErrorChain;

#[test]
fn error_chain_prints_every_source() {
    let e = fitmirror::garment::DbError::Io {
        path: "/g/a.garment".into(),
        op: "open",
        source: std::io::Error::from_raw_os_error(libc::EACCES),
    };
    let s = ErrorChain(&e).to_string();
    assert!(s.starts_with("/g/a.garment: open: "), "{s}");
    assert!(s.contains("Permission denied"), "{s}");
}
