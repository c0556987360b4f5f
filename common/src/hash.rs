//! `state_hash` (docs/design.md §4): a SHA-256 over the bits of the plant state at every
//! tick. Equal runs give equal hashes; any difference in any bit at any tick changes
//! it. Streaming and allocation-free, so the plant can feed it every tick.

use sha2::{Digest, Sha256};

#[derive(Clone)]
pub struct StateHasher {
    inner: Sha256,
}

impl Default for StateHasher {
    fn default() -> Self {
        Self::new()
    }
}

impl StateHasher {
    pub fn new() -> Self {
        Self { inner: Sha256::new() }
    }

    pub fn update_tick(&mut self, seq: u64, state: &[f64]) {
        self.inner.update(seq.to_le_bytes());
        for x in state {
            self.inner.update(x.to_bits().to_le_bytes());
        }
    }

    /// Hex digest of everything fed so far (the hasher keeps going).
    pub fn hex(&self) -> String {
        let d = self.inner.clone().finalize();
        let mut s = String::with_capacity(64);
        for b in d.iter() {
            s.push_str(&format!("{b:02x}"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_bit_changes_the_hash() {
        let mut a = StateHasher::new();
        let mut b = StateHasher::new();
        a.update_tick(0, &[1.0, 2.0]);
        b.update_tick(0, &[1.0, 2.0]);
        assert_eq!(a.hex(), b.hex());
        b.update_tick(1, &[1.0, f64::from_bits(2.0f64.to_bits() ^ 1)]);
        a.update_tick(1, &[1.0, 2.0]);
        assert_ne!(a.hex(), b.hex());
        assert_eq!(a.hex().len(), 64);
    }
}
