//! Collision bookkeeping: one event per touch, not one per tick.
//!
//! A contact with an object begins when the chair's footprint would overlap it and ends
//! only once the footprint has backed off by `RELEASE_MARGIN_M`, so a chair pressed
//! against a whiteboard, or jiggling at its edge, is one collision.

use crate::geometry::{Rect, World};

/// How far the chair must back away before a touch is over (m).
pub const RELEASE_MARGIN_M: f64 = 0.02;

#[derive(Debug, Clone, Default)]
pub struct Contacts {
    touching: Vec<bool>,
    pub total: u32,
}

/// Objects whose solids overlap `footprint` (within the chair's height band).
pub fn overlapping(
    world: &World,
    footprint: &Rect,
    clearance_m: f64,
    height_m: f64,
    out: &mut Vec<usize>,
) {
    out.clear();
    for s in &world.solids {
        if s.z_max > clearance_m
            && s.z_min < height_m
            && !out.contains(&s.object)
            && s.overlaps(footprint)
        {
            out.push(s.object);
        }
    }
    // Over the edge of a drop-off: the chair's footprint reaches past where the floor ends.
    for d in &world.drops {
        if !out.contains(&d.object) && d.overlaps(footprint) {
            out.push(d.object);
        }
    }
}

impl Contacts {
    pub fn new(objects: usize) -> Self {
        Self {
            touching: vec![false; objects],
            total: 0,
        }
    }

    /// Follows `objects` objects from now on (after one was added).
    pub fn track(&mut self, objects: usize) {
        self.touching.resize(objects, false);
    }

    /// `hit`: objects touched this step; `near`: objects within the release margin.
    /// Returns the objects whose contact began now.
    pub fn update(&mut self, hit: &[usize], near: &[usize]) -> Vec<usize> {
        let mut began = Vec::new();
        for (obj, touching) in self.touching.iter_mut().enumerate() {
            if hit.contains(&obj) {
                if !*touching {
                    *touching = true;
                    self.total += 1;
                    began.push(obj);
                }
            } else if !near.contains(&obj) {
                *touching = false;
            }
        }
        began
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressing_and_jiggling_is_one_touch_and_backing_off_ends_it() {
        let mut c = Contacts::new(2);
        assert_eq!(c.update(&[0], &[0]), vec![0]);
        for _ in 0..50 {
            assert!(c.update(&[0], &[0]).is_empty());
            assert!(c.update(&[], &[0]).is_empty(), "still within the margin");
        }
        assert_eq!(c.total, 1);
        c.update(&[], &[]);
        assert_eq!(
            c.update(&[0], &[0]),
            vec![0],
            "a second touch after backing off"
        );
        assert_eq!(c.total, 2);
    }
}
