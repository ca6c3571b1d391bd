//! The frame shared by plan files and part files: one CBOR map that opens with its magic
//! tag and, from plan file version 4 and part file version 6, closes with a checksum.
//!
//! ```text
//! A5                                     a map (of 5 entries for a plan, 4 for a part)
//!    65 "magic"  77 "uplan universal(n) plan"   the magic tag, always first
//!    67 "version" 04                            the format version
//!    ...                                        the payload
//!    68 "checksum" 44 C0 C1 C2 C3               always last: CRC-32 (IEEE, as zlib),
//!                                               big-endian, of every byte before C0
//! ```
//!
//! The checksum covers the whole file but its own four bytes — the magic tag, the version,
//! the map's length and every key included — so any change after writing is found before
//! anything in the file is decoded, let alone trusted. CRC-32 rather than a hash: it detects
//! *every* single-bit error and every burst of up to 32 bits, not just nearly all; the
//! damage it guards against is a disk, a copy or a transfer, not an adversary (anyone can
//! recompute it, as anyone can the SHA-256 fingerprint); and it runs at memory speed.
//!
//! Reading, in order: an empty file; a file that does not begin with the magic tag is
//! foreign ("not a uplan plan file"), and one that ends inside it is truncated; a file that
//! ends with the checksum entry is checked against it ("corrupt: checksum mismatch"); then
//! the CBOR is decoded (ending inside it is "truncated"), bytes after the map are refused,
//! and the version is read (above the newest this build knows: "written by a newer
//! uplan", whatever the number). A file of a checked version that does not end with the
//! checksum entry is refused as corrupt ("checksum missing"); an older version, written
//! before the checksum, has none and is read unchecked. A later version that changes what
//! the checksum covers must also rename its field, so that this build does not call its
//! files corrupt.

use ciborium::Value;
use serde::{Serialize, Serializer};

/// One file format: plan file or part file.
pub(crate) struct Format {
    /// The value of the `magic` field, which opens the file.
    pub magic: &'static str,
    /// "plan" or "part", for messages.
    pub what: &'static str,
    /// The newest version this build reads (and the one it writes).
    pub newest: u32,
    /// The first version that carries a checksum.
    pub checked_since: u32,
}

/// The value of the `checksum` field when serializing: four bytes that [`seal`] fills in.
pub(crate) struct Checksum;

impl Serialize for Checksum {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(&[0; 4])
    }
}

/// The file's last 14 bytes: the key `checksum` and a byte string of four.
const TRAILER: &[u8] = b"\x68checksum\x44";
const TRAILER_LEN: usize = TRAILER.len() + 4;

/// Serialize `file`, a struct whose first field is `magic` and whose last is
/// `checksum: Checksum`, and fill in the checksum.
pub(crate) fn seal<T: Serialize>(file: &T) -> Vec<u8> {
    let mut out = Vec::new();
    ciborium::into_writer(file, &mut out).expect("in-memory CBOR cannot fail");
    let body = out.len() - 4;
    assert!(
        out.ends_with(b"\x68checksum\x44\0\0\0\0"),
        "the checksum is not the file's last field"
    );
    let crc = crc32fast::hash(&out[..body]);
    out[body..].copy_from_slice(&crc.to_be_bytes());
    out
}

/// The CBOR head of a text string of `len` bytes.
fn text_head(len: usize) -> Vec<u8> {
    match len {
        0..24 => vec![0x60 | len as u8],
        24..256 => vec![0x78, len as u8],
        _ => unreachable!("a short literal"),
    }
}

/// A file's map, decoded, and its version, once the frame has been checked.
pub(crate) struct Opened {
    pub value: Value,
    /// At least [`Format::checked_since`] only if a checksum covered the file.
    pub version: u32,
}

impl Opened {
    /// The file's map as `T`; the error is serde's message, plain (ciborium's own
    /// `Display` shows it as `Custom("missing field `stats`")`).
    pub fn decoded<T: serde::de::DeserializeOwned>(&self) -> Result<T, String> {
        self.value.deserialized().map_err(|e| {
            let ciborium::value::Error::Custom(message) = e;
            message.replace('`', "'")
        })
    }
}

/// The bytes that follow the map's head in every file of format `f`: the key `magic` and
/// its value.
fn magic_tag(f: &Format) -> Vec<u8> {
    let mut tag = text_head(5);
    tag.extend_from_slice(b"magic");
    tag.extend(text_head(f.magic.len()));
    tag.extend_from_slice(f.magic.as_bytes());
    tag
}

/// How many bytes [`begins_with_magic`] looks at: the map's head and the magic tag.
pub(crate) fn magic_prefix_len(f: &Format) -> usize {
    1 + magic_tag(f).len()
}

/// Do `bytes` begin as a file of format `f` does, map head and magic tag whole?
pub(crate) fn begins_with_magic(bytes: &[u8], f: &Format) -> bool {
    let tag = magic_tag(f);
    bytes.len() > tag.len() && agrees_with_magic(bytes, &tag)
}

/// Do `bytes` agree with a map head and then `tag`, as far as they go (a file cut inside
/// the tag agrees)?
fn agrees_with_magic(bytes: &[u8], tag: &[u8]) -> bool {
    let Some((head, after_head)) = bytes.split_first() else {
        return false;
    };
    let common = after_head.len().min(tag.len());
    head & 0xe0 == 0xa0 && after_head[..common] == tag[..common]
}

/// Check the frame of `bytes` and decode its map; the error says what is wrong.
pub(crate) fn open(bytes: &[u8], f: &Format) -> Result<Opened, String> {
    let what = f.what;
    if bytes.is_empty() {
        return Err(format!("empty file, not a uplan {what} file"));
    }
    let tag = magic_tag(f);
    if !agrees_with_magic(bytes, &tag) {
        return Err(format!(
            "not a uplan {what} file (it does not begin with the magic tag)"
        ));
    }
    if bytes.len() <= 1 + tag.len() {
        return Err(truncated());
    }
    let body = bytes.len() - 4;
    let sealed = bytes.len() >= 1 + tag.len() + TRAILER_LEN
        && bytes[bytes.len() - TRAILER_LEN..body] == *TRAILER;
    if sealed {
        let stored = u32::from_be_bytes(bytes[body..].try_into().expect("four bytes"));
        if crc32fast::hash(&bytes[..body]) != stored {
            return Err(mismatch());
        }
    }
    let mut reader = bytes;
    let value: Value = ciborium::from_reader(&mut reader).map_err(|e| match e {
        ciborium::de::Error::Io(_) => truncated(),
        other => format!("corrupt: not valid CBOR ({other})"),
    })?;
    if !reader.is_empty() {
        return Err(format!(
            "corrupt: {} unexpected bytes after the {what}",
            reader.len()
        ));
    }
    let Value::Map(fields) = &value else {
        return Err("corrupt: not a CBOR map".into());
    };
    let version = fields
        .iter()
        .find(|(key, _)| key.as_text() == Some("version"))
        .and_then(|(_, v)| v.as_integer())
        .map(i128::from)
        .filter(|&v| v >= 0)
        .ok_or("corrupt: no format version")?;
    if version > i128::from(f.newest) {
        return Err(format!(
            "written by a newer uplan (format version {version}; this build reads up to {})",
            f.newest
        ));
    }
    let version = version as u32;
    if version == 0 {
        return Err("corrupt: format version 0".into());
    }
    // The checksum entry must be the map's last, as `seal` writes it: then `sealed` saw it.
    let last_is_checksum = matches!(
        fields.last(),
        Some((k, Value::Bytes(b))) if k.as_text() == Some("checksum") && b.len() == 4
    );
    if version >= f.checked_since && !(sealed && last_is_checksum) {
        return Err(format!(
            "corrupt: checksum missing (format version {version} ends with one; the file was \
             damaged after it was written)"
        ));
    }
    Ok(Opened { value, version })
}

/// Flip every bit of `bytes`, a sealed file of format `f`, one at a time, and read each
/// with `refused` (which fails if the reader accepts it or panics): all must be refused by
/// the checksum, but for those in the magic tag and the map's head before it, and those in
/// the checksum's own key. How many the checksum refused, and of how many flips.
#[cfg(test)]
pub(crate) fn flip_every_bit(
    bytes: &[u8],
    f: &Format,
    refused: impl Fn(&[u8], &str) -> String,
) -> (usize, usize) {
    let (mut by_checksum, mut flips) = (0, 0);
    for at in 0..bytes.len() {
        for bit in 0..8 {
            let mut b = bytes.to_vec();
            b[at] ^= 1 << bit;
            let e = refused(&b, &format!("byte {at} bit {bit}"));
            flips += 1;
            if e.contains("checksum mismatch") {
                by_checksum += 1;
            } else {
                let in_tag = at < 1 + 6 + 1 + f.magic.len();
                let in_trailer = at >= bytes.len() - TRAILER_LEN && at < bytes.len() - 4;
                assert!(in_tag || in_trailer, "byte {at} bit {bit}: {e}");
            }
        }
    }
    (by_checksum, flips)
}

fn truncated() -> String {
    "truncated: the file ends inside its data".into()
}

fn mismatch() -> String {
    "corrupt: checksum mismatch (the file was damaged after it was written)".into()
}
