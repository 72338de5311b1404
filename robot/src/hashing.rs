//! A fast hash for grid keys (a few small integers from our own arithmetic, no adversary):
//! a multiply-xorshift, for the voxel map and the sets that thin points to one per cell.
//! The standard library's SipHash resists hash flooding, which these keys cannot cause,
//! and cost a tenth of a cycle where every LiDAR and camera point goes through a set.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

#[derive(Debug, Clone, Copy, Default)]
pub struct KeyHasher(u64);

const MIX: u64 = 0x9E37_79B9_7F4A_7C15;

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        let mut h = self.0;
        h ^= h >> 29;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^ (h >> 32)
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x0100_0000_01B3);
        }
    }
    fn write_u8(&mut self, v: u8) {
        self.0 = (self.0.rotate_left(21) ^ u64::from(v)).wrapping_mul(MIX);
    }
    fn write_i32(&mut self, v: i32) {
        self.0 = (self.0.rotate_left(21) ^ (v as u32 as u64)).wrapping_mul(MIX);
    }
    fn write_i64(&mut self, v: i64) {
        self.0 = (self.0.rotate_left(21) ^ v as u64).wrapping_mul(MIX);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(21) ^ v).wrapping_mul(MIX);
    }
    fn write_usize(&mut self, v: usize) {
        self.0 = (self.0 ^ v as u64).wrapping_mul(MIX);
    }
}

/// A hash map keyed by grid cells.
pub type CellMap<K, V> = HashMap<K, V, BuildHasherDefault<KeyHasher>>;
/// A hash set of grid cells.
pub type CellSet<K> = HashSet<K, BuildHasherDefault<KeyHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbouring_cells_spread_over_the_buckets() {
        // 64 × 64 neighbouring cells: the low 12 bits (what a table of 4096 uses) differ
        // for nearly all of them.
        let low: CellSet<u64> = (-32i64..32)
            .flat_map(|x| (-32i64..32).map(move |y| (x, y)))
            .map(|k| {
                let mut h = KeyHasher::default();
                std::hash::Hash::hash(&k, &mut h);
                h.finish() & 0xfff
            })
            .collect();
        assert!(low.len() > 2400, "{} distinct of 4096", low.len());
    }
}
