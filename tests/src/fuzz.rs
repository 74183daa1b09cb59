//! A stable-toolchain fuzzer for npr's loaders: seeded byte-level and structure-aware
//! mutations of seed files, each case run under `catch_unwind` with a time limit.
//!
//! Structure-aware mutations keep a file well-formed enough to get past its outer checks and
//! reach the decoder behind them: a pose cache's header counts are changed and its CRC-32
//! recomputed, a gzip stream is decompressed, mutated and recompressed, a GLB's JSON chunk is
//! edited as JSON and the chunk lengths fixed, a safetensors header is edited as JSON (its
//! checksum dropped so the shape and offset checks are reached), JSON files have a value
//! replaced or a key removed, text formats (OBJ, libigl's DMAT/TGF) have lines and numbers
//! changed. Byte-level mutations (bit flips, interesting integers, inserted, deleted, repeated
//! and spliced ranges, truncation) are applied to everything.

use std::any::Any;
use std::io::{Read, Write};
use std::sync::mpsc;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

/// How a seed file is laid out, which decides its structure-aware mutations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Format {
    /// Line-oriented text with numbers: OBJ, DMAT, TGF, a checkpoint pointer.
    Text,
    /// A JSON document.
    Json,
    /// JSON lines (a training log).
    JsonLines,
    /// npr-data's binary pose cache (`NPRPOSE\0`, counts, CRC-32 at the end).
    PoseCache,
    /// A gzip stream around another format.
    Gzip(Box<Format>),
    /// Binary glTF: a 12-byte header, a JSON chunk and a BIN chunk.
    Glb,
    /// safetensors: a little-endian u64 header length, a JSON header, the tensor bytes.
    Safetensors,
    /// PNG: chunks of length, type, data and CRC-32.
    Png,
    /// Anything else: byte-level mutations only.
    Binary,
}

impl Format {
    /// The format a file name implies.
    pub fn of(name: &str) -> Self {
        let lower = name.to_ascii_lowercase();
        if let Some(inner) = lower.strip_suffix(".gz") {
            return Format::Gzip(Box::new(Format::of(inner)));
        }
        match lower.rsplit('.').next().unwrap_or("") {
            "json" => Format::Json,
            "jsonl" => Format::JsonLines,
            "poseset" => Format::PoseCache,
            "glb" => Format::Glb,
            "png" => Format::Png,
            "safetensors" => Format::Safetensors,
            "obj" | "dmat" | "tgf" | "txt" => Format::Text,
            _ if lower == "latest" => Format::Text,
            _ => Format::Binary,
        }
    }
}

/// Integers that sit on boundaries: zero, one, sign and width limits, and a count (10¹²) that
/// no loader may allocate for.
const INTERESTING: [u64; 12] = [
    0,
    1,
    2,
    3,
    0x7f,
    0xff,
    0x7fff_ffff,
    0xffff_ffff,
    1 << 32,
    1_000_000_000_000,
    i64::MAX as u64,
    u64::MAX,
];

/// Replacement numbers for text and JSON.
const NUMBERS: [&str; 16] = [
    "0",
    "-1",
    "1",
    "2",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e309",
    "-0",
    "4294967296",
    "18446744073709551616",
    "1000000000000",
    "0.5",
    "",
    "x",
];

/// A seeded mutation engine.
pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    /// A mutator whose choices all follow from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The generator, for callers choosing seeds and files with the same stream.
    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    /// One to three mutations of `data` (a file of `format`); `donor` is another seed for
    /// splicing.
    pub fn mutate(&mut self, format: &Format, data: &[u8], donor: &[u8]) -> Vec<u8> {
        let mut out = data.to_vec();
        for _ in 0..self.rng.random_range(1..=3) {
            out = if self.rng.random_bool(0.6) {
                self.structured(format, &out, donor)
            } else {
                self.bytes(out, donor)
            };
        }
        out
    }

    fn structured(&mut self, format: &Format, data: &[u8], donor: &[u8]) -> Vec<u8> {
        match format {
            Format::Text => self.text(data),
            Format::Json => self.json(data).unwrap_or_else(|| self.text(data)),
            Format::JsonLines => self.json_lines(data),
            Format::PoseCache => self.pose_cache(data, donor),
            Format::Gzip(inner) => self.gzip(inner, data, donor),
            Format::Glb => self.glb(data, donor),
            Format::Safetensors => self.safetensors(data, donor),
            Format::Png => self.png(data, donor),
            Format::Binary => self.bytes(data.to_vec(), donor),
        }
    }

    /// Byte-level: a bit flip, an interesting integer written over, a range deleted, inserted,
    /// repeated or spliced from the donor, or the tail cut off.
    pub fn bytes(&mut self, mut data: Vec<u8>, donor: &[u8]) -> Vec<u8> {
        let len = data.len();
        let at = |rng: &mut ChaCha8Rng| {
            if len == 0 {
                0
            } else {
                rng.random_range(0..len)
            }
        };
        match self.rng.random_range(0..8) {
            0 if len > 0 => {
                let i = at(&mut self.rng);
                data[i] ^= 1 << self.rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = at(&mut self.rng);
                data[i] = self.rng.random();
            }
            2 if len >= 8 => {
                let i = self.rng.random_range(0..=len - 8);
                let v = INTERESTING[self.rng.random_range(0..INTERESTING.len())];
                let width = [1, 2, 4, 8][self.rng.random_range(0..4)];
                data[i..i + width].copy_from_slice(&v.to_le_bytes()[..width]);
            }
            3 if len > 0 => {
                let i = at(&mut self.rng);
                let n = self.rng.random_range(1..=(len - i).min(256));
                data.drain(i..i + n);
            }
            4 => {
                let i = at(&mut self.rng);
                let n = self.rng.random_range(1..=64);
                let fill: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
                data.splice(i..i, fill);
            }
            5 if len > 0 => {
                let i = at(&mut self.rng);
                let n = self.rng.random_range(1..=(len - i).min(1024));
                let copy = data[i..i + n].to_vec();
                let j = at(&mut self.rng);
                data.splice(j..j, copy);
            }
            6 if !donor.is_empty() && len > 0 => {
                let i = at(&mut self.rng);
                let j = self.rng.random_range(0..donor.len());
                data.truncate(i);
                data.extend_from_slice(&donor[j..]);
            }
            _ => {
                let keep = self.rng.random_range(0..=len);
                data.truncate(keep);
            }
        }
        data
    }

    /// Lines and numbers: a line deleted, repeated or swapped, a number token replaced.
    fn text(&mut self, data: &[u8]) -> Vec<u8> {
        let text = String::from_utf8_lossy(data);
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        if lines.is_empty() {
            return NUMBERS[self.rng.random_range(0..NUMBERS.len())].into();
        }
        let i = self.rng.random_range(0..lines.len());
        match self.rng.random_range(0..4) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let line = lines[i].clone();
                lines.insert(self.rng.random_range(0..=lines.len()), line);
            }
            2 => {
                let j = self.rng.random_range(0..lines.len());
                lines.swap(i, j);
            }
            _ => {
                let mut tokens: Vec<String> =
                    lines[i].split_whitespace().map(str::to_owned).collect();
                if !tokens.is_empty() {
                    let t = self.rng.random_range(0..tokens.len());
                    tokens[t] = NUMBERS[self.rng.random_range(0..NUMBERS.len())].into();
                }
                lines[i] = tokens.join(" ");
            }
        }
        let mut out = lines.join("\n");
        out.push('\n');
        out.into_bytes()
    }

    /// A random node of the document replaced by an odd value, or an object key removed, or an
    /// array shortened or extended; `None` when `data` is not JSON.
    fn json(&mut self, data: &[u8]) -> Option<Vec<u8>> {
        let mut doc: Value = serde_json::from_slice(data).ok()?;
        self.mutate_value(&mut doc);
        serde_json::to_vec_pretty(&doc).ok()
    }

    fn mutate_value(&mut self, doc: &mut Value) {
        // Walk down a random path, stopping at a random depth.
        let mut node = doc;
        loop {
            let descend = self.rng.random_bool(0.7);
            let children = match node {
                Value::Object(map) => map.len(),
                Value::Array(items) => items.len(),
                _ => 0,
            };
            if !descend || children == 0 {
                break;
            }
            let k = self.rng.random_range(0..children);
            node = match node {
                Value::Object(map) => map.values_mut().nth(k).expect("k < len"),
                Value::Array(items) => &mut items[k],
                _ => unreachable!("children > 0"),
            };
        }
        match (self.rng.random_range(0..4), &mut *node) {
            (0, Value::Object(map)) if !map.is_empty() => {
                let k = self.rng.random_range(0..map.len());
                let key = map.keys().nth(k).expect("k < len").clone();
                map.remove(&key);
            }
            (0, Value::Array(items)) if !items.is_empty() => {
                let keep = self.rng.random_range(0..items.len());
                items.truncate(keep);
            }
            (1, Value::Array(items)) if !items.is_empty() => {
                let copy = items[self.rng.random_range(0..items.len())].clone();
                items.push(copy);
            }
            _ => *node = self.odd_value(),
        }
    }

    fn odd_value(&mut self) -> Value {
        match self.rng.random_range(0..9) {
            0 => Value::Null,
            1 => Value::Bool(self.rng.random()),
            2 => serde_json::json!(-1),
            3 => serde_json::json!(INTERESTING[self.rng.random_range(0..INTERESTING.len())]),
            4 => serde_json::json!(1e300),
            5 => serde_json::json!(0.5),
            6 => Value::String(NUMBERS[self.rng.random_range(0..NUMBERS.len())].into()),
            7 => serde_json::json!([]),
            _ => serde_json::json!({}),
        }
    }

    fn json_lines(&mut self, data: &[u8]) -> Vec<u8> {
        let text = String::from_utf8_lossy(data);
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        if lines.is_empty() || self.rng.random_bool(0.3) {
            return self.text(data);
        }
        let i = self.rng.random_range(0..lines.len());
        if let Some(bytes) = self.json(lines[i].as_bytes()) {
            let v: Value = serde_json::from_slice(&bytes).expect("just written");
            lines[i] = v.to_string();
        }
        let mut out = lines.join("\n");
        out.push('\n');
        out.into_bytes()
    }

    /// A header field (version, flags, a count, a transform value) or a name length set to an
    /// interesting value, or the body mutated, then (mostly) the CRC-32 made to match again.
    fn pose_cache(&mut self, data: &[u8], donor: &[u8]) -> Vec<u8> {
        const HEADER: usize = 80;
        let mut out = data.to_vec();
        if out.len() < HEADER + 4 {
            return self.bytes(out, donor);
        }
        let v = INTERESTING[self.rng.random_range(0..INTERESTING.len())];
        match self.rng.random_range(0..4) {
            0 => {
                // version (u32 at 8) or flags (u32 at 12)
                let at = [8, 12][self.rng.random_range(0..2)];
                out[at..at + 4].copy_from_slice(&(v as u32).to_le_bytes());
            }
            1 => {
                // #V, #F, N or the name block length
                let at = 16 + 8 * self.rng.random_range(0..4);
                out[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
            2 => {
                let at = 48 + 8 * self.rng.random_range(0..4);
                let x = [f64::NAN, f64::INFINITY, 0.0, -1.0, 1e300][self.rng.random_range(0..5)];
                out[at..at + 8].copy_from_slice(&x.to_le_bytes());
            }
            _ => {
                // Inside the name block or the body: a name length, a face index, a coordinate.
                let at = self.rng.random_range(HEADER..out.len() - 8);
                let width = [4, 8][self.rng.random_range(0..2)];
                out[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
            }
        }
        if self.rng.random_bool(0.9) {
            let body = out.len() - 4;
            let crc = crc32fast::hash(&out[..body]);
            out[body..].copy_from_slice(&crc.to_le_bytes());
        }
        out
    }

    fn gzip(&mut self, inner: &Format, data: &[u8], donor: &[u8]) -> Vec<u8> {
        let mut plain = Vec::new();
        if flate2::read::GzDecoder::new(data)
            .read_to_end(&mut plain)
            .is_err()
        {
            return self.bytes(data.to_vec(), donor);
        }
        let mutated = self.structured(inner, &plain, donor);
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(&mutated).expect("in memory");
        enc.finish().expect("in memory")
    }

    /// The JSON chunk edited as JSON (lengths and padding fixed), or the BIN chunk's bytes.
    fn glb(&mut self, data: &[u8], donor: &[u8]) -> Vec<u8> {
        let Some((json, bin)) = split_glb(data) else {
            return self.bytes(data.to_vec(), donor);
        };
        let (json, bin) = if self.rng.random_bool(0.75) {
            (
                self.json(json).unwrap_or_else(|| self.text(json)),
                bin.to_vec(),
            )
        } else {
            (json.to_vec(), self.bytes(bin.to_vec(), donor))
        };
        join_glb(&json, &bin)
    }

    /// The JSON header edited (shapes, dtypes, offsets) with the checksum usually dropped so the
    /// loaders' structural checks are reached, or the tensor bytes changed without a checksum.
    fn safetensors(&mut self, data: &[u8], donor: &[u8]) -> Vec<u8> {
        let Some(n) = data
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
            .filter(|&n| n <= data.len() - 8)
        else {
            return self.bytes(data.to_vec(), donor);
        };
        let Ok(mut header) = serde_json::from_slice::<Value>(&data[8..8 + n]) else {
            return self.bytes(data.to_vec(), donor);
        };
        let mut tensors = data[8 + n..].to_vec();
        if self.rng.random_bool(0.7)
            && let Some(meta) = header
                .get_mut("__metadata__")
                .and_then(Value::as_object_mut)
        {
            meta.remove("npr.crc32");
        }
        if self.rng.random_bool(0.6) {
            self.mutate_value(&mut header);
        } else {
            tensors = self.bytes(tensors, donor);
        }
        let header = serde_json::to_vec(&header).expect("a value");
        let mut out = (header.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(&header);
        out.extend_from_slice(&tensors);
        out
    }
}

impl Mutator {
    /// One chunk's data (IHDR's size, depth and colour type; IDAT's compressed bytes) or its
    /// length changed, the chunk's CRC-32 made to match again so the decoder reads it.
    fn png(&mut self, data: &[u8], donor: &[u8]) -> Vec<u8> {
        let mut chunks = Vec::new();
        let mut at = 8;
        while let Some(len) = data
            .get(at..at + 4)
            .map(|b| u32::from_be_bytes(b.try_into().expect("4 bytes")) as usize)
        {
            if at + 12 + len > data.len() {
                break;
            }
            chunks.push((at, len));
            at += 12 + len;
        }
        if chunks.is_empty() {
            return self.bytes(data.to_vec(), donor);
        }
        let (start, len) = chunks[self.rng.random_range(0..chunks.len())];
        let kind = data[start + 4..start + 8].to_vec();
        let body = data[start + 8..start + 8 + len].to_vec();
        let body = if self.rng.random_bool(0.5) && body.len() >= 4 {
            let mut b = body;
            let i = self.rng.random_range(0..=b.len() - 4);
            let v = INTERESTING[self.rng.random_range(0..INTERESTING.len())] as u32;
            b[i..i + 4].copy_from_slice(&v.to_be_bytes());
            b
        } else {
            self.bytes(body, donor)
        };
        let mut chunk = (body.len() as u32).to_be_bytes().to_vec();
        chunk.extend_from_slice(&kind);
        chunk.extend_from_slice(&body);
        chunk.extend_from_slice(&crc32fast::hash(&chunk[4..]).to_be_bytes());
        let mut out = data[..start].to_vec();
        out.extend_from_slice(&chunk);
        out.extend_from_slice(&data[start + 12 + len..]);
        out
    }
}

/// A GLB's JSON and BIN chunk contents, when the container is intact.
fn split_glb(data: &[u8]) -> Option<(&[u8], &[u8])> {
    let u32_at = |o: usize| -> Option<usize> {
        Some(u32::from_le_bytes(data.get(o..o + 4)?.try_into().ok()?) as usize)
    };
    if data.get(..4)? != b"glTF" {
        return None;
    }
    let json_len = u32_at(12)?;
    let json = data.get(20..20 + json_len)?;
    let rest = 20 + json_len;
    let bin = match u32_at(rest) {
        Some(bin_len) => data.get(rest + 8..rest + 8 + bin_len)?,
        None => &[],
    };
    Some((json, bin))
}

/// A GLB from chunk contents, lengths and 4-byte padding as the format asks.
fn join_glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |v: &[u8], with: u8| {
        let mut v = v.to_vec();
        while !v.len().is_multiple_of(4) {
            v.push(with);
        }
        v
    };
    let (json, bin) = (pad(json, b' '), pad(bin, 0));
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    out
}

/// Command-line mutations: a token removed, repeated, swapped, or replaced by an odd value.
pub fn mutate_args(rng: &mut ChaCha8Rng, args: &[String], donor: &[String]) -> Vec<String> {
    const ODD: [&str; 14] = [
        "",
        "-",
        "--",
        "-1",
        "nan",
        "inf",
        "1e309",
        "18446744073709551616",
        "--steps",
        "--out",
        "--help",
        "--version",
        "Ω",
        "--seed=-3",
    ];
    let mut out = args.to_vec();
    for _ in 0..rng.random_range(1..=3) {
        let i = rng.random_range(1..out.len().max(2));
        match rng.random_range(0..5) {
            0 if out.len() > 1 && i < out.len() => {
                out.remove(i);
            }
            1 if i < out.len() => {
                let t = out[i].clone();
                out.insert(rng.random_range(1..=out.len()), t);
            }
            2 if out.len() > 2 => {
                let (j, last) = (rng.random_range(1..out.len()), out.len() - 1);
                out.swap(i.min(last), j);
            }
            3 if !donor.is_empty() => {
                let t = donor[rng.random_range(0..donor.len())].clone();
                out.insert(i.min(out.len()), t);
            }
            _ => {
                let odd = ODD[rng.random_range(0..ODD.len())].to_owned();
                if i < out.len() {
                    out[i] = odd;
                } else {
                    out.push(odd);
                }
            }
        }
    }
    out
}

/// How one case ended.
#[derive(Debug)]
pub enum Verdict {
    /// Accepted: the input was (still) valid.
    Accepted,
    /// Refused with an error; its message.
    Refused(String),
    /// Panicked; the panic message.
    Panicked(String),
    /// Still running after the time limit.
    Hung,
}

/// Runs `case` on its own thread, catching a panic and giving up after `limit` (the thread is
/// left behind: a hang fails the run anyway).
pub fn run_case(
    limit: Duration,
    case: impl FnOnce() -> Result<(), String> + Send + 'static,
) -> Verdict {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(case));
        let _ = tx.send(outcome);
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(Ok(()))) => Verdict::Accepted,
        Ok(Ok(Err(message))) => Verdict::Refused(message),
        Ok(Err(payload)) => Verdict::Panicked(panic_message(payload.as_ref())),
        Err(mpsc::RecvTimeoutError::Timeout) => Verdict::Hung,
        Err(mpsc::RecvTimeoutError::Disconnected) => {
            Verdict::Panicked("the case thread died".into())
        }
    }
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_follow_the_seed() {
        let seed = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let a: Vec<_> = (0..20)
            .map(|_| Mutator::new(7).mutate(&Format::Text, seed, b""))
            .collect();
        let mut m = Mutator::new(7);
        assert_eq!(a[0], m.mutate(&Format::Text, seed, b""));
        let distinct: std::collections::HashSet<_> = (0..50)
            .map(|_| m.mutate(&Format::Text, seed, b""))
            .collect();
        assert!(distinct.len() > 10, "{}", distinct.len());
    }

    #[test]
    fn glb_chunks_round_trip() {
        let glb = join_glb(br#"{"asset":{"version":"2.0"}}"#, &[1, 2, 3]);
        assert_eq!(glb.len() % 4, 0);
        let (json, bin) = split_glb(&glb).unwrap();
        assert!(json.starts_with(br#"{"asset""#));
        assert_eq!(&bin[..3], &[1, 2, 3]);
    }

    #[test]
    fn pose_cache_mutations_keep_the_checksum_mostly() {
        let mut data = b"NPRPOSE\0".to_vec();
        data.resize(200, 7);
        let body = data.len() - 4;
        let crc = crc32fast::hash(&data[..body]);
        data[body..].copy_from_slice(&crc.to_le_bytes());
        let mut m = Mutator::new(1);
        let intact = (0..100)
            .filter(|_| {
                let out = m.pose_cache(&data, b"");
                let body = out.len() - 4;
                crc32fast::hash(&out[..body]).to_le_bytes() == out[body..]
            })
            .count();
        assert!((80..100).contains(&intact), "{intact}");
    }

    #[test]
    fn a_panic_and_a_hang_are_told_apart() {
        // Generous: the panic hook may resolve a backtrace before the unwind is caught.
        let limit = Duration::from_secs(20);
        assert!(matches!(run_case(limit, || Ok(())), Verdict::Accepted));
        assert!(matches!(
            run_case(limit, || Err("no".into())),
            Verdict::Refused(m) if m == "no"
        ));
        assert!(matches!(
            run_case(limit, || panic!("boom")),
            Verdict::Panicked(m) if m == "boom"
        ));
        assert!(matches!(
            run_case(Duration::from_millis(200), || {
                std::thread::sleep(Duration::from_secs(2));
                Ok(())
            }),
            Verdict::Hung
        ));
    }
}
