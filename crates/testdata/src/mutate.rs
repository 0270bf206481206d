//! Seeded byte mutations for the stable-Rust fuzz harnesses of binary and JSON formats: the
//! same seed gives the same inputs, so a failure found in CI is replayed by running the test.

/// xorshift64*: small, deterministic, good enough to pick mutations.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// Values that break size and count fields: zero, one, the sign and width boundaries.
const INTERESTING: &[u64] = &[
    0,
    1,
    0x7F,
    0xFF,
    0x7FFF,
    0xFFFF,
    0x7FFF_FFFF,
    0xFFFF_FFFF,
    0x7FFF_FFFF_FFFF_FFFF,
    u64::MAX,
];

/// Text that breaks JSON and NPY headers: numbers out of range, wrong types, structure.
const TOKENS: &[&str] = &[
    "1e999",
    "-1",
    "0",
    "NaN",
    "null",
    "true",
    "\"x\"",
    "[]",
    "{}",
    ",",
    ":",
    "(",
    ")",
    "4611686018427387904",
    "18446744073709551616",
    "1e9",
    "'<f8'",
    "'|u1'",
    "\\u0000",
];

/// `seed` with 1-4 mutations: bit flips, overwritten fields (1, 2, 4 or 8 bytes of an
/// interesting value), inserted tokens, deleted or duplicated spans, truncation.
pub fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(d.len() + 1);
        match rng.below(8) {
            0 | 1 if !d.is_empty() => {
                let i = at.min(d.len() - 1);
                d[i] ^= 1 << rng.below(8);
            }
            2 | 3 => {
                let width = [1, 2, 4, 8][rng.below(4)];
                let v = INTERESTING[rng.below(INTERESTING.len())].to_le_bytes();
                for (k, b) in v.iter().take(width).enumerate() {
                    if let Some(slot) = d.get_mut(at + k) {
                        *slot = *b;
                    }
                }
            }
            4 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                d.splice(at..at, t.iter().copied());
            }
            5 => {
                let end = (at + 1 + rng.below(64)).min(d.len());
                d.drain(at.min(end)..end);
            }
            6 => {
                let end = (at + 1 + rng.below(200)).min(d.len());
                let span: Vec<u8> = d[at.min(end)..end].to_vec();
                let to = rng.below(d.len() + 1);
                d.splice(to..to, span);
            }
            _ => d.truncate(at),
        }
    }
    d
}

/// How many inputs a harness runs: `CHOREO_FUZZ_SECS=N` runs for N seconds instead of
/// `default` inputs (the CI setting).
pub fn budget(default: usize) -> (usize, Option<std::time::Duration>) {
    match std::env::var("CHOREO_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
    {
        Some(s) => (usize::MAX, Some(std::time::Duration::from_secs(s))),
        None => (default, None),
    }
}
