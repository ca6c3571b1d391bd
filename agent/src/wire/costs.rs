//! A table's costs on the wire: one CBOR byte string holding the CBOR sequence (RFC 8742)
//! of the costs, each a CBOR unsigned integer in its shortest form (RFC 8949 §3.1, major
//! type 0).
//!
//! The bytes of each cost are exactly those of an element of a CBOR array of them; only
//! the header differs (a byte-string length instead of an element count). What changes is
//! who reads them: through serde, ciborium decodes an array element by element — a header
//! pull, a conversion and a visitor call per cost — and that was a third of an agent's
//! CPU per tick with tables of tens of thousands of entries (measured with `perf` on star
//! K = 8, n = 4). A byte string is one copy for ciborium, and the loop below reads the
//! integers off it directly.

use serde::de::{self, Deserializer, Visitor};
use serde::Serializer;
use std::fmt;

/// Bytes of an unsigned integer — or of a header carrying that length — in CBOR.
pub(super) fn uint_len(v: u64) -> u64 {
    match v {
        0..=23 => 1,
        24..=0xff => 2,
        0x100..=0xffff => 3,
        0x1_0000..=0xffff_ffff => 5,
        _ => 9,
    }
}

/// The length of the CBOR sequence of `costs`.
pub(super) fn sequence_len(costs: &[u64]) -> u64 {
    costs.iter().map(|&c| uint_len(c)).sum()
}

/// Append `v` as a CBOR unsigned integer, shortest form.
fn put(out: &mut Vec<u8>, v: u64) {
    match v {
        0..=23 => out.push(v as u8),
        24..=0xff => out.extend_from_slice(&[24, v as u8]),
        0x100..=0xffff => {
            out.push(25);
            out.extend_from_slice(&(v as u16).to_be_bytes());
        }
        0x1_0000..=0xffff_ffff => {
            out.push(26);
            out.extend_from_slice(&(v as u32).to_be_bytes());
        }
        _ => {
            out.push(27);
            out.extend_from_slice(&v.to_be_bytes());
        }
    }
}

/// The CBOR sequence of `costs`.
pub fn pack(costs: &[u64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(sequence_len(costs) as usize);
    for &c in costs {
        put(&mut out, c);
    }
    out
}

/// Read a CBOR sequence of unsigned integers. `None` when anything else is in it, when an
/// integer is cut short, or when one is not in its shortest form: a receiver accepts
/// exactly what [`pack`] writes, so that a table's bytes — what the DPOP bound counts —
/// have one meaning.
pub fn unpack(bytes: &[u8]) -> Option<Vec<u64>> {
    let width = |head: u8| match head {
        0..=23 => Some(0),
        24 => Some(1),
        25 => Some(2),
        26 => Some(4),
        27 => Some(8),
        _ => None,
    };
    // Count first, so the vector is allocated once and to size: a cost takes one to nine
    // bytes, and a guess from the byte count would be wrong by up to nine times.
    let (mut count, mut at) = (0, 0);
    while at < bytes.len() {
        at += 1 + width(bytes[at])?;
        count += 1;
    }
    if at != bytes.len() {
        return None;
    }
    let mut costs = Vec::with_capacity(count);
    let mut rest = bytes;
    while let Some((&head, tail)) = rest.split_first() {
        let w = width(head)?;
        let (arg, tail) = tail.split_at(w);
        let v = match w {
            0 => head as u64,
            _ => arg.iter().fold(0u64, |v, &b| v << 8 | b as u64),
        };
        if uint_len(v) != 1 + w as u64 {
            return None;
        }
        costs.push(v);
        rest = tail;
    }
    Some(costs)
}

/// `#[serde(with = "costs")]` for a table's `Vec<u64>`.
pub fn serialize<S: Serializer>(costs: &[u64], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(&pack(costs))
}

/// The inverse of [`serialize`]; anything but a byte string of a well-formed sequence is
/// an error (and so a malformed message).
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u64>, D::Error> {
    struct Sequence;
    impl Visitor<'_> for Sequence {
        type Value = Vec<u64>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a byte string holding a CBOR sequence of unsigned integers")
        }
        fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Vec<u64>, E> {
            unpack(v).ok_or_else(|| E::custom("not a CBOR sequence of unsigned integers"))
        }
    }
    // Not `deserialize_bytes`: ciborium serves that only up to its 4 KiB scratch buffer.
    d.deserialize_byte_buf(Sequence)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn each_cost_is_written_as_ciborium_writes_an_integer() {
        for v in [0, 23, 24, 255, 256, 65535, 65536, 1 << 32, u64::MAX] {
            let mut want = Vec::new();
            ciborium::into_writer(&v, &mut want).unwrap();
            assert_eq!(pack(&[v]), want, "{v}");
            assert_eq!(uint_len(v), want.len() as u64, "{v}");
        }
    }

    #[test]
    fn anything_but_shortest_unsigned_integers_is_refused() {
        assert_eq!(unpack(&[]), Some(vec![]));
        assert_eq!(unpack(&[0x20]), None, "a negative integer");
        assert_eq!(unpack(&[0x18]), None, "cut short");
        assert_eq!(unpack(&[0x19, 0x01]), None, "cut short");
        assert_eq!(unpack(&[0x18, 0x05]), None, "5 fits in the head");
        assert_eq!(unpack(&[0x19, 0x00, 0xff]), None, "255 fits in one byte");
        assert_eq!(unpack(&[0x1c]), None, "a reserved width");
        assert_eq!(unpack(&[0x18, 0x18]), Some(vec![24]));
    }

    #[test]
    fn a_table_of_65535_entries_travels_whole() {
        // Larger than any decoder's scratch buffer, and the largest table a part has.
        use crate::wire::{decode, encode, Body, Envelope, Peer, Tag, PROTOCOL};
        let costs: Vec<u64> = (0..65535u64).map(|i| i * 37 % 100_003).collect();
        let e = Envelope {
            protocol: PROTOCOL,
            tag: Tag(1),
            tick: 3,
            sender: Peer::Agent(2),
            body: Body::Table { costs },
        };
        let got = decode(&encode(&e), Tag(1));
        assert!(got == Ok(e), "the table did not round-trip");
    }

    proptest! {
        #[test]
        fn pack_then_unpack_is_the_identity(
            costs in prop::collection::vec(
                prop_oneof![0u64..30, 0u64..70_000, any::<u64>(), Just(u64::MAX)],
                0..200,
            )
        ) {
            let bytes = pack(&costs);
            prop_assert_eq!(bytes.len() as u64, sequence_len(&costs));
            prop_assert_eq!(unpack(&bytes), Some(costs));
        }

        #[test]
        fn unpack_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..64)) {
            if let Some(costs) = unpack(&bytes) {
                prop_assert_eq!(pack(&costs), bytes);
            }
        }
    }
}
