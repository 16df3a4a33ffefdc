//! Bottles: YARP's self-describing binary lists (`doc/data_rep.dox`, "Standard data
//! representation format", and `libYARP_os/src/yarp/os/impl/BottleImpl.cpp`, `Storable.cpp`
//! of YARP 3.5).
//!
//! A Bottle is a list: a tag (`BOTTLE_TAG_LIST` = 256, plus the code of its items when all
//! of them share one primitive code), the item count, then the items, each preceded by its
//! own code unless the list is so specialised. All numbers are little-endian. A nested list
//! is written as its code in the parent, then its count and items (its own tag is not
//! repeated). Strings are a length and bytes: YARP 3.5 writes no trailing NUL (the
//! document's `[5:"this"]` is YARP 2's form, which ended them with one), and one trailing
//! NUL is dropped on reading, so both forms read the same. Vocabs are four
//! characters packed into an `i32`, the first in the lowest byte.
//!
//! [`Value::encode_into`] writes a list exactly as YARP does (the golden files in
//! `yarp/golden/` hold captured bytes); [`decode`] reads one from a byte slice and
//! [`read_from`] from a stream, taking exactly the bytes the Bottle spans (a reply on the
//! tcp carrier is not framed by a length). Dicts are refused ([`BottleError::Unsupported`]).

use std::fmt;
use std::io::Read;

/// `BOTTLE_TAG_INT8`.
pub const TAG_INT8: i32 = 32;
/// `BOTTLE_TAG_INT16`.
pub const TAG_INT16: i32 = 64;
/// `BOTTLE_TAG_INT32`.
pub const TAG_INT32: i32 = 1;
/// `BOTTLE_TAG_INT64`.
pub const TAG_INT64: i32 = 1 + 16;
/// `BOTTLE_TAG_VOCAB32`.
pub const TAG_VOCAB32: i32 = 1 + 8;
/// `BOTTLE_TAG_FLOAT32`.
pub const TAG_FLOAT32: i32 = 128;
/// `BOTTLE_TAG_FLOAT64`.
pub const TAG_FLOAT64: i32 = 2 + 8;
/// `BOTTLE_TAG_STRING`.
pub const TAG_STRING: i32 = 4;
/// `BOTTLE_TAG_BLOB`.
pub const TAG_BLOB: i32 = 4 + 8;
/// `BOTTLE_TAG_LIST`.
pub const TAG_LIST: i32 = 256;
/// `BOTTLE_TAG_DICT`.
pub const TAG_DICT: i32 = 512;

/// Longest list, string or blob accepted from the wire: a corrupt length must not make a
/// reader allocate gigabytes.
pub const MAX_LEN: usize = 1 << 24;
/// Deepest nesting accepted from the wire.
pub const MAX_DEPTH: usize = 32;

/// What can go wrong reading a Bottle.
#[derive(Debug, thiserror::Error)]
pub enum BottleError {
    /// The bytes ended inside the Bottle.
    #[error("the Bottle ends early: {0}")]
    Truncated(#[from] std::io::Error),
    /// A code no YARP 3 type has.
    #[error("unknown Bottle item code {0}")]
    UnknownCode(i32),
    /// A type this implementation does not read.
    #[error("unsupported Bottle item ({0}); catchds reads lists of numbers, vocabs, strings and blobs")]
    Unsupported(&'static str),
    /// A length beyond [`MAX_LEN`] or negative, or nesting beyond [`MAX_DEPTH`].
    #[error("a Bottle length or depth out of range: {0}")]
    OutOfRange(i64),
    /// The outermost value is not a list.
    #[error("the Bottle's tag {0} is not a list tag")]
    NotAList(i32),
    /// Bytes left over after a Bottle read from a slice.
    #[error("{0} bytes after the end of the Bottle")]
    Trailing(usize),
}

/// One item of a Bottle.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `int8`.
    Int8(i8),
    /// `int16`.
    Int16(i16),
    /// `int32`.
    Int32(i32),
    /// `int64`.
    Int64(i64),
    /// A vocab, e.g. `[get]` (see [`vocab`]).
    Vocab(i32),
    /// `float32`.
    Float32(f32),
    /// `float64`.
    Float64(f64),
    /// A string.
    Str(String),
    /// Raw bytes.
    Blob(Vec<u8>),
    /// A nested list.
    List(Vec<Value>),
}

/// The vocab of up to four ASCII characters, as `yarp::os::createVocab32` packs it.
pub const fn vocab(s: &str) -> i32 {
    let b = s.as_bytes();
    let mut v: u32 = 0;
    let mut i = 0;
    while i < b.len() && i < 4 {
        v |= (b[i] as u32) << (8 * i);
        i += 1;
    }
    v as i32
}

/// The characters of a vocab.
pub fn vocab_text(v: i32) -> String {
    v.to_le_bytes()
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as char)
        .collect()
}

impl Value {
    /// A vocab item.
    pub fn vocab(s: &str) -> Self {
        Value::Vocab(vocab(s))
    }

    /// A string item.
    pub fn str(s: &str) -> Self {
        Value::Str(s.to_owned())
    }

    /// The item's type code.
    pub fn code(&self) -> i32 {
        match self {
            Value::Int8(_) => TAG_INT8,
            Value::Int16(_) => TAG_INT16,
            Value::Int32(_) => TAG_INT32,
            Value::Int64(_) => TAG_INT64,
            Value::Vocab(_) => TAG_VOCAB32,
            Value::Float32(_) => TAG_FLOAT32,
            Value::Float64(_) => TAG_FLOAT64,
            Value::Str(_) => TAG_STRING,
            Value::Blob(_) => TAG_BLOB,
            Value::List(items) => TAG_LIST + speciality(items),
        }
    }

    /// The number, if the item is one (integers widen, vocabs are not numbers).
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int8(x) => Some(f64::from(x)),
            Value::Int16(x) => Some(f64::from(x)),
            Value::Int32(x) => Some(f64::from(x)),
            Value::Int64(x) => Some(x as f64),
            Value::Float32(x) => Some(f64::from(x)),
            Value::Float64(x) => Some(x),
            _ => None,
        }
    }

    /// The integer, if the item is an integer.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int8(x) => Some(i64::from(x)),
            Value::Int16(x) => Some(i64::from(x)),
            Value::Int32(x) => Some(i64::from(x)),
            Value::Int64(x) => Some(x),
            _ => None,
        }
    }

    /// The vocab, if the item is one.
    pub fn as_vocab(&self) -> Option<i32> {
        match *self {
            Value::Vocab(v) => Some(v),
            _ => None,
        }
    }

    /// The string, if the item is one.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The items, if the item is a list.
    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Value::List(items) => Some(items),
            _ => None,
        }
    }

    /// This value, which must be a list, as a top-level Bottle appended to `out`.
    pub fn encode_into(items: &[Value], out: &mut Vec<u8>) {
        let spec = speciality(items);
        put_i32(out, TAG_LIST + spec);
        write_items(items, spec, out);
    }

    /// A top-level Bottle of `items`.
    pub fn encode(items: &[Value]) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 + 12 * items.len());
        Self::encode_into(items, &mut out);
        out
    }

    fn write_raw(&self, out: &mut Vec<u8>) {
        match self {
            Value::Int8(x) => out.push(*x as u8),
            Value::Int16(x) => out.extend_from_slice(&x.to_le_bytes()),
            Value::Int32(x) | Value::Vocab(x) => put_i32(out, *x),
            Value::Int64(x) => out.extend_from_slice(&x.to_le_bytes()),
            Value::Float32(x) => out.extend_from_slice(&x.to_le_bytes()),
            Value::Float64(x) => out.extend_from_slice(&x.to_le_bytes()),
            Value::Str(s) => {
                put_i32(out, s.len() as i32);
                out.extend_from_slice(s.as_bytes());
            }
            Value::Blob(b) => {
                put_i32(out, b.len() as i32);
                out.extend_from_slice(b);
            }
            Value::List(items) => write_items(items, speciality(items), out),
        }
    }
}

/// The common primitive code of `items`, or 0 (YARP's `subCoder`: lists are never
/// specialised, nor an empty list).
fn speciality(items: &[Value]) -> i32 {
    let Some(first) = items.first() else { return 0 };
    let c = first.code();
    if c & (TAG_LIST | TAG_DICT) != 0 || items.iter().any(|v| v.code() != c) {
        0
    } else {
        c
    }
}

fn write_items(items: &[Value], spec: i32, out: &mut Vec<u8>) {
    put_i32(out, items.len() as i32);
    for v in items {
        if spec == 0 {
            put_i32(out, v.code());
        }
        v.write_raw(out);
    }
}

fn put_i32(out: &mut Vec<u8>, x: i32) {
    out.extend_from_slice(&x.to_le_bytes());
}

fn read_i32(r: &mut impl Read) -> Result<i32, BottleError> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(i32::from_le_bytes(b))
}

fn read_len(r: &mut impl Read) -> Result<usize, BottleError> {
    let n = read_i32(r)?;
    usize::try_from(n)
        .ok()
        .filter(|&n| n <= MAX_LEN)
        .ok_or(BottleError::OutOfRange(i64::from(n)))
}

fn read_bytes(r: &mut impl Read, n: usize) -> Result<Vec<u8>, BottleError> {
    let mut v = Vec::new();
    r.take(n as u64).read_to_end(&mut v)?;
    if v.len() != n {
        return Err(BottleError::Truncated(std::io::ErrorKind::UnexpectedEof.into()));
    }
    Ok(v)
}

fn read_value(r: &mut impl Read, code: i32, depth: usize) -> Result<Value, BottleError> {
    let mut b8 = [0u8; 8];
    Ok(match code {
        TAG_INT8 => {
            let mut b = [0u8; 1];
            r.read_exact(&mut b)?;
            Value::Int8(b[0] as i8)
        }
        TAG_INT16 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            Value::Int16(i16::from_le_bytes(b))
        }
        TAG_INT32 => Value::Int32(read_i32(r)?),
        TAG_VOCAB32 => Value::Vocab(read_i32(r)?),
        TAG_INT64 => {
            r.read_exact(&mut b8)?;
            Value::Int64(i64::from_le_bytes(b8))
        }
        TAG_FLOAT32 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)?;
            Value::Float32(f32::from_le_bytes(b))
        }
        TAG_FLOAT64 => {
            r.read_exact(&mut b8)?;
            Value::Float64(f64::from_le_bytes(b8))
        }
        TAG_STRING => {
            let n = read_len(r)?;
            let mut bytes = read_bytes(r, n)?;
            if bytes.last() == Some(&0) {
                bytes.pop();
            }
            Value::Str(String::from_utf8_lossy(&bytes).into_owned())
        }
        TAG_BLOB => {
            let n = read_len(r)?;
            Value::Blob(read_bytes(r, n)?)
        }
        c if c & TAG_DICT != 0 => return Err(BottleError::Unsupported("dict")),
        c if c & TAG_LIST != 0 => Value::List(read_items(r, c & !TAG_LIST, depth + 1)?),
        c => return Err(BottleError::UnknownCode(c)),
    })
}

fn read_items(r: &mut impl Read, spec: i32, depth: usize) -> Result<Vec<Value>, BottleError> {
    if depth > MAX_DEPTH {
        return Err(BottleError::OutOfRange(depth as i64));
    }
    let n = read_len(r)?;
    let mut items = Vec::with_capacity(n.min(4096));
    for _ in 0..n {
        let code = if spec == 0 { read_i32(r)? } else { spec };
        items.push(read_value(r, code, depth)?);
    }
    Ok(items)
}

/// Reads one top-level Bottle from `r`, consuming exactly its bytes.
pub fn read_from(r: &mut impl Read) -> Result<Vec<Value>, BottleError> {
    let tag = read_i32(r)?;
    if tag & TAG_LIST == 0 || tag & TAG_DICT != 0 {
        return Err(BottleError::NotAList(tag));
    }
    read_items(r, tag & !TAG_LIST, 0)
}

/// Decodes a top-level Bottle that fills `bytes` exactly.
pub fn decode(bytes: &[u8]) -> Result<Vec<Value>, BottleError> {
    let mut r = bytes;
    let items = read_from(&mut r)?;
    if !r.is_empty() {
        return Err(BottleError::Trailing(r.len()));
    }
    Ok(items)
}

/// A Bottle in YARP's text form, e.g. `[is] axes 16`, for logs and errors.
pub struct Text<'a>(pub &'a [Value]);

impl fmt::Display for Text<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            match v {
                Value::Vocab(x) => write!(f, "[{}]", vocab_text(*x))?,
                Value::Str(s) => write!(f, "{s:?}")?,
                Value::List(items) => write!(f, "({})", Text(items))?,
                Value::Blob(b) => write!(f, "{{{} bytes}}", b.len())?,
                Value::Float64(x) => write!(f, "{x:?}")?,
                Value::Float32(x) => write!(f, "{x:?}")?,
                other => write!(f, "{}", other.as_i64().unwrap_or_default())?,
            }
        }
        Ok(())
    }
}

/// Parses a line of YARP's text form into a Bottle, as `yarp rpc` does for what is typed:
/// `[voc]` vocabs, integers, floats (with a `.` or an exponent), `"quoted"` or bare
/// strings, `( … )` lists. Enough for RPC commands; an unbalanced parenthesis is an error.
pub fn parse_text(line: &str) -> Result<Vec<Value>, String> {
    fn atom(tok: &str) -> Value {
        if let Some(v) = tok.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
            return Value::vocab(v);
        }
        if let Ok(i) = tok.parse::<i32>() {
            return Value::Int32(i);
        }
        if let Ok(x) = tok.parse::<f64>() {
            return Value::Float64(x);
        }
        Value::str(tok)
    }
    let mut stack: Vec<Vec<Value>> = vec![Vec::new()];
    let mut chars = line.chars().peekable();
    while let Some(&c) = chars.peek() {
        match c {
            c if c.is_whitespace() => {
                chars.next();
            }
            '(' => {
                chars.next();
                stack.push(Vec::new());
            }
            ')' => {
                chars.next();
                let done = stack.pop().ok_or("unbalanced ')'")?;
                stack.last_mut().ok_or("unbalanced ')'")?.push(Value::List(done));
            }
            '"' => {
                chars.next();
                let mut s = String::new();
                loop {
                    match chars.next() {
                        Some('"') => break,
                        Some('\\') => s.extend(chars.next()),
                        Some(c) => s.push(c),
                        None => return Err("unterminated string".into()),
                    }
                }
                stack.last_mut().ok_or("unbalanced ')'")?.push(Value::Str(s));
            }
            _ => {
                let mut tok = String::new();
                while let Some(&c) = chars.peek() {
                    if c.is_whitespace() || c == '(' || c == ')' {
                        break;
                    }
                    tok.push(c);
                    chars.next();
                }
                stack.last_mut().ok_or("unbalanced ')'")?.push(atom(&tok));
            }
        }
    }
    if stack.len() != 1 {
        return Err("unbalanced '('".into());
    }
    Ok(stack.pop().unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_examples_encode_as_data_rep_dox_shows() {
        // "The list of primes less than 20": [4:257] [4:8] [4:2] [4:3] ...
        let primes: Vec<Value> = [2, 3, 5, 7, 11, 13, 17, 19].map(Value::Int32).to_vec();
        let words: Vec<i32> = Value::encode(&primes)
            .chunks(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert_eq!(words, [257, 8, 2, 3, 5, 7, 11, 13, 17, 19]);
        // (91 92 93) (this is "good list"): [256] [2] [257] [3] 91 92 93 [260] [4] [5]"this" ...
        let b = Value::encode(&[
            Value::List([91, 92, 93].map(Value::Int32).to_vec()),
            Value::List(["this", "is", "a", "good list"].map(Value::str).to_vec()),
        ]);
        assert_eq!(&b[..8], &[0, 1, 0, 0, 2, 0, 0, 0]);
        assert_eq!(i32::from_le_bytes([b[8], b[9], b[10], b[11]]), 257);
        assert_eq!(i32::from_le_bytes([b[28], b[29], b[30], b[31]]), 260);
        // YARP 3.5 writes "this" without the NUL YARP 2 (and the document) had.
        assert_eq!(&b[36..44], b"\x04\0\0\0this");
        assert_eq!(decode(&b).expect("round trip").len(), 2);
    }

    #[test]
    fn every_kind_of_item_round_trips() {
        let items = vec![
            Value::vocab("get"),
            Value::Int8(-3),
            Value::Int16(-300),
            Value::Int32(-7),
            Value::Int64(1 << 40),
            Value::Float32(1.5),
            Value::Float64(-2.25),
            Value::str("a string"),
            Value::Blob(vec![0, 255, 7]),
            Value::List(vec![]),
            Value::List(vec![Value::Float64(1.0), Value::Float64(2.0)]),
            Value::List(vec![Value::List(vec![Value::Int32(1)]), Value::str("x")]),
        ];
        let bytes = Value::encode(&items);
        assert_eq!(decode(&bytes).expect("decodes"), items);
        let mut stream = &bytes[..];
        assert_eq!(read_from(&mut stream).expect("reads"), items);
        assert!(stream.is_empty(), "read_from takes exactly the Bottle");
    }

    #[test]
    fn corrupt_bottles_are_refused_without_allocating_their_claims() {
        assert!(matches!(decode(&[1, 0, 0, 0]), Err(BottleError::NotAList(1))));
        // A list claiming 2^31-1 items.
        assert!(matches!(
            decode(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]),
            Err(BottleError::OutOfRange(_))
        ));
        // A string claiming more bytes than follow.
        assert!(matches!(
            decode(&[0, 1, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 100, 0, 0, 0, b'a']),
            Err(BottleError::Truncated(_))
        ));
        assert!(matches!(
            decode(&[0, 1, 0, 0, 1, 0, 0, 0, 99, 0, 0, 0]),
            Err(BottleError::UnknownCode(99))
        ));
        let mut deep = Vec::new();
        for _ in 0..40 {
            deep.extend_from_slice(&[0, 1, 0, 0, 1, 0, 0, 0]);
        }
        assert!(decode(&deep).is_err());
        let mut trailing = Value::encode(&[Value::Int32(1)]);
        trailing.push(0);
        assert!(matches!(decode(&trailing), Err(BottleError::Trailing(1))));
    }

    #[test]
    fn vocabs_pack_the_first_character_lowest() {
        assert_eq!(
            vocab("get"),
            i32::from(b'g') | i32::from(b'e') << 8 | i32::from(b't') << 16
        );
        assert_eq!(vocab_text(vocab("dpog")), "dpog");
        assert_eq!(
            Text(&parse_text("set icmd cmod 0 [pos]").expect("parses")).to_string(),
            "\"set\" \"icmd\" \"cmod\" 0 [pos]"
        );
        let parsed = parse_text("[set] [posg] 2 (7 8) (1.5 2.0)").expect("parses");
        assert_eq!(parsed[3], Value::List(vec![Value::Int32(7), Value::Int32(8)]));
        assert!(parse_text("(1 2").is_err());
    }
}
