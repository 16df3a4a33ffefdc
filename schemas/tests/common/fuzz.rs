//! A structure-aware fuzz harness for the codec: it mutates the encodings of sample
//! messages (bit flips, truncation, insertions, splices, random bytes, and, through the
//! MessagePack structure, values replaced by hostile ones: NaN, ±∞, huge integers, wrong
//! types, long strings and arrays, deep nesting, missing, duplicated, renamed and unknown
//! fields) and holds `codec::decode` to its contract: every payload decodes to a valid
//! message or a typed error, never a panic, and what decodes re-encodes to bytes that decode
//! to the same message. Used by `tests/fuzz.rs` (CI) and `examples/fuzz_wire.rs`.
#![allow(dead_code, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fmt::Debug;
use std::panic::{AssertUnwindSafe, catch_unwind};

use catchds_schemas::codec::{self, Message};
use rmpv::Value;

/// splitmix64: a seeded stream, the same on every machine.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9e37_79b9_7f4a_7c15)
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// What a run saw.
#[derive(Debug, Default)]
pub struct Report {
    pub cases: usize,
    pub decoded: usize,
    pub refused: usize,
    /// Refusals by the first words of their message.
    pub reasons: BTreeMap<String, usize>,
}

/// A contract broken: the payload and what happened.
#[derive(Debug)]
pub struct Failure {
    pub message: &'static str,
    pub payload_hex: String,
    pub what: String,
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn hostile(rng: &mut Rng) -> Value {
    match rng.below(16) {
        0 => Value::Nil,
        1 => Value::Boolean(rng.next() & 1 == 1),
        2 => Value::from(f64::NAN),
        3 => Value::from(if rng.next() & 1 == 1 {
            f64::INFINITY
        } else {
            f64::NEG_INFINITY
        }),
        4 => Value::from(u64::MAX),
        5 => Value::from(i64::MIN),
        6 => Value::from(-1i64),
        7 => Value::from(rng.next() as f64 * 1e-300),
        8 => {
            let n = rng.below(40);
            Value::from(String::from_utf8_lossy(&rng.bytes(n)).into_owned())
        }
        9 => Value::from("x".repeat(1 + rng.below(5000))),
        10 => {
            let n = rng.below(64);
            Value::Binary(rng.bytes(n))
        }
        11 => Value::Array((0..rng.below(300)).map(|i| Value::from(i as f64)).collect()),
        12 => Value::Array(vec![]),
        13 => Value::Map(vec![]),
        14 => {
            let mut v = Value::from(0);
            for _ in 0..rng.below(200) {
                v = Value::Array(vec![v]);
            }
            v
        }
        _ => Value::from(f32::NAN),
    }
}

/// Edits one place of `v`, chosen at random down its structure.
fn mutate_value(v: &mut Value, rng: &mut Rng, depth: usize) {
    match v {
        Value::Map(entries) if !entries.is_empty() && depth < 8 && rng.below(3) != 0 => {
            let i = rng.below(entries.len());
            match rng.below(6) {
                0 => {
                    entries.remove(i);
                }
                1 => {
                    let e = entries[i].clone();
                    entries.push(e);
                }
                2 => entries[i].0 = Value::from(format!("{}x", entries[i].0.as_str().unwrap_or("k"))),
                3 => entries.push((Value::from("unknown_field"), hostile(rng))),
                _ => mutate_value(&mut entries[i].1, rng, depth + 1),
            }
        }
        Value::Array(items) if !items.is_empty() && depth < 8 && rng.below(3) != 0 => {
            let i = rng.below(items.len());
            match rng.below(4) {
                0 => {
                    items.remove(i);
                }
                1 => {
                    let e = items[i].clone();
                    items.push(e);
                }
                _ => mutate_value(&mut items[i], rng, depth + 1),
            }
        }
        other => *other = hostile(rng),
    }
}

/// One mutated payload from the seeds' encodings.
pub fn mutate(seeds: &[Vec<u8>], rng: &mut Rng) -> Vec<u8> {
    let mut b = seeds[rng.below(seeds.len())].clone();
    match rng.below(7) {
        0 => {
            let n = rng.below(96);
            rng.bytes(n)
        }
        1 => {
            for _ in 0..1 + rng.below(4) {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
            b
        }
        2 => {
            b.truncate(rng.below(b.len() + 1));
            b
        }
        3 => {
            let at = rng.below(b.len() + 1);
            let n = 1 + rng.below(8);
            let ins = rng.bytes(n);
            b.splice(at..at, ins);
            b
        }
        4 => {
            let other = &seeds[rng.below(seeds.len())];
            let cut = rng.below(b.len() + 1);
            let from = rng.below(other.len() + 1);
            b.truncate(cut);
            b.extend_from_slice(&other[from..]);
            b
        }
        _ => {
            let Ok(mut v) = rmpv::decode::read_value(&mut &b[..]) else {
                return b;
            };
            for _ in 0..1 + rng.below(3) {
                mutate_value(&mut v, rng, 0);
            }
            let mut out = Vec::with_capacity(b.len());
            rmpv::encode::write_value(&mut out, &v).unwrap();
            out
        }
    }
}

/// Runs `cases` mutated payloads of `samples` through `codec::decode::<M>`.
pub fn run<M: Message + PartialEq + Debug>(
    samples: &[M],
    cases: usize,
    seed: u64,
) -> Result<Report, Failure> {
    let seeds: Vec<Vec<u8>> = samples.iter().map(codec::encode).collect();
    let mut rng = Rng::new(seed);
    let mut r = Report::default();
    let fail = |payload: &[u8], what: String| Failure {
        message: M::NAME,
        payload_hex: hex(payload),
        what,
    };
    for _ in 0..cases {
        let payload = mutate(&seeds, &mut rng);
        r.cases += 1;
        let got = catch_unwind(AssertUnwindSafe(|| codec::decode::<M>(&payload)))
            .map_err(|_| fail(&payload, "decode panicked".into()))?;
        match got {
            Ok(m) => {
                r.decoded += 1;
                let again = codec::encode(&m);
                match codec::decode::<M>(&again) {
                    Ok(m2) if m2 == m => {}
                    Ok(m2) => {
                        return Err(fail(
                            &payload,
                            format!("re-encoded it decodes differently: {m:?} vs {m2:?}"),
                        ));
                    }
                    Err(e) => return Err(fail(&payload, format!("re-encoded it is refused: {e}"))),
                }
            }
            Err(e) => {
                r.refused += 1;
                let text = e.to_string();
                if text.is_empty() {
                    return Err(fail(&payload, "an error with no message".into()));
                }
                let key: String = text.split_whitespace().take(4).collect::<Vec<_>>().join(" ");
                *r.reasons.entry(key).or_default() += 1;
            }
        }
    }
    Ok(r)
}
