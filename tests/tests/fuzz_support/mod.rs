//! Shared pieces of the fuzz and property tests (tests/tests/fuzz_*.rs, each includes this module
//! with `mod fuzz_support;`): the case count knob, a case counter for the report, and a minimal
//! PNG writer for mutated map images.
#![allow(dead_code)]

use std::sync::atomic::{AtomicU64, Ordering};

/// Environment variable scaling every fuzz test's case count (default [`DEFAULT_CASES`]).
pub const ENV_CASES: &str = "PGAP_FUZZ_CASES";
/// Base case count per fuzz test when [`ENV_CASES`] is unset (CI).
pub const DEFAULT_CASES: u32 = 4096;

/// Cases for a test of relative cost `weight` (1.0: cheap, in-memory; 0.1: a planning cycle).
pub fn cases(weight: f64) -> u32 {
    let base: u32 = std::env::var(ENV_CASES).ok().and_then(|v| v.parse().ok()).unwrap_or(DEFAULT_CASES);
    ((base as f64 * weight).round() as u32).max(1)
}

/// A proptest configuration with `cases` cases that writes no regression files into the
/// repository (a failure prints its minimal input) and shrinks for a bounded time.
pub fn config(cases: u32) -> proptest::test_runner::Config {
    proptest::test_runner::Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 2048,
        max_shrink_time: 30_000,
        ..Default::default()
    }
}

/// Counts executed cases per test and prints the total when dropped (at the end of a test).
#[derive(Debug)]
pub struct CaseCounter {
    name: &'static str,
    n: AtomicU64,
}

impl CaseCounter {
    /// A counter reporting under `name`.
    pub const fn new(name: &'static str) -> Self {
        Self { name, n: AtomicU64::new(0) }
    }

    /// One more case.
    pub fn hit(&self) {
        self.n.fetch_add(1, Ordering::Relaxed);
    }

    /// Cases counted so far.
    pub fn get(&self) -> u64 {
        self.n.load(Ordering::Relaxed)
    }

    /// Prints the count.
    pub fn report(&self) {
        eprintln!("{}: {} cases", self.name, self.get());
    }
}

/// CRC-32 (IEEE) of `data`, as PNG chunks use it.
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u32, 0u32);
    for &d in data {
        a = (a + d as u32) % 65521;
        b = (b + a) % 65521;
    }
    (b << 16) | a
}

/// Appends a PNG chunk with its length and CRC.
pub fn png_chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let mut c = kind.to_vec();
    c.extend_from_slice(data);
    out.extend_from_slice(&c);
    out.extend_from_slice(&crc32(&c).to_be_bytes());
}

/// zlib stream of `raw` in stored (uncompressed) deflate blocks.
pub fn zlib_stored(raw: &[u8]) -> Vec<u8> {
    let mut z = vec![0x78, 0x01];
    let mut chunks = raw.chunks(65_535).peekable();
    if chunks.peek().is_none() {
        z.extend_from_slice(&[1, 0, 0, 0xFF, 0xFF]);
    }
    while let Some(c) = chunks.next() {
        z.push(u8::from(chunks.peek().is_none()));
        let len = c.len() as u16;
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(c);
    }
    z.extend_from_slice(&adler32(raw).to_be_bytes());
    z
}

/// A PNG with header fields as given and `raw` (filter bytes included) as image data. Header
/// fields are not checked: the point is to write malformed files too.
pub fn png(width: u32, height: u32, bit_depth: u8, color_type: u8, interlace: u8, raw: &[u8]) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[bit_depth, color_type, 0, 0, interlace]);
    png_chunk(&mut out, b"IHDR", &ihdr);
    if color_type == 3 {
        let palette: Vec<u8> = (0..=255u8).flat_map(|v| [v, v, v]).collect();
        png_chunk(&mut out, b"PLTE", &palette);
    }
    png_chunk(&mut out, b"IDAT", &zlib_stored(raw));
    png_chunk(&mut out, b"IEND", &[]);
    out
}

/// A valid 8-bit greyscale PNG of `pixels` (row-major, row 0 at the top).
pub fn grey_png(width: u32, height: u32, pixels: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity(pixels.len() + height as usize);
    for row in pixels.chunks(width as usize) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    png(width, height, 8, 0, 0, &raw)
}
