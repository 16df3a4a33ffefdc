//! The codec under 10⁴ structure-aware mutations per message type (`tests/common/fuzz.rs`):
//! every payload decodes to a valid message or a typed error, never a panic, and what
//! decodes re-encodes to bytes that decode the same. `cargo run --release -p
//! catchds-schemas --example fuzz_wire -- --cases N` runs more.
#![allow(clippy::unwrap_used)]

mod common;

#[test]
fn ten_thousand_mutations_of_every_message_decode_or_are_refused_never_panic() {
    let reports = common::fuzz_all(10_000, 1)
        .unwrap_or_else(|f| panic!("{}: {} on the payload {}", f.message, f.what, f.payload_hex));
    assert_eq!(reports.len(), 17);
    for (name, r) in &reports {
        assert_eq!(r.cases, 10_000, "{name}");
        // Both paths were taken: the mutations reach valid messages and refusals.
        assert!(r.refused > 1000, "{name}: only {} refused", r.refused);
        assert!(r.decoded > 0, "{name}: no mutation decoded: {:?}", r.reasons);
    }
}
