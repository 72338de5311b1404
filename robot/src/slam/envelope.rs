//! A sparse symmetric positive-definite solve for the pose graph's normal equations: the
//! matrix in envelope (skyline) form, its rows ordered by reverse Cuthill–McKee, factored
//! by Cholesky.
//!
//! A keyframe graph is a chain with a few loop edges: ordered along the chain (and, where a
//! loop joins two stretches of it, interleaved by the ordering), each row of the matrix has
//! its non-zeros within a short distance of the diagonal, and Cholesky's fill stays inside
//! that envelope. The cost is the sum of the rows' envelope widths squared, not the cube of
//! the size. Every sum runs in a fixed order, so a solve gives the same bits every time.

/// A symmetric matrix of `n × n` blocks of 3 × 3, given by its non-zero blocks, and a
/// solver for it.
#[derive(Debug, Clone)]
pub struct BlockSystem {
    n: usize,
    /// The blocks (row ≥ column, lower triangle), by (row, column).
    blocks: std::collections::BTreeMap<(usize, usize), [[f64; 3]; 3]>,
}

impl BlockSystem {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            blocks: Default::default(),
        }
    }

    /// Adds `m` to block (`i`, `j`) and, mirrored, to (`j`, `i`).
    pub fn add(&mut self, i: usize, j: usize, m: &[[f64; 3]; 3]) {
        let (r, c, transpose) = if i >= j { (i, j, false) } else { (j, i, true) };
        let b = self.blocks.entry((r, c)).or_insert([[0.0; 3]; 3]);
        for (a, row) in b.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v += if transpose { m[k][a] } else { m[a][k] };
            }
        }
    }

    /// Solves `H x = rhs` (3 entries a block). None when `H` is not positive definite.
    pub fn solve(&self, rhs: &[f64]) -> Option<Vec<f64>> {
        if rhs.len() != 3 * self.n {
            return None;
        }
        let order = self.ordering();
        // position[block] = where the block goes.
        let mut position = vec![0; self.n];
        for (p, &b) in order.iter().enumerate() {
            position[b] = p;
        }
        let size = 3 * self.n;
        // Each row's first column in the envelope.
        let mut first: Vec<usize> = (0..size).collect();
        for &(i, j) in self.blocks.keys() {
            let (pi, pj) = (position[i], position[j]);
            let (hi, lo) = (pi.max(pj), pi.min(pj));
            for a in 0..3 {
                let row = 3 * hi + a;
                first[row] = first[row].min(3 * lo);
            }
        }
        // Rows of the envelope: row r holds columns first[r]..=r.
        let mut start = Vec::with_capacity(size + 1);
        let mut total = 0;
        for (r, f) in first.iter().enumerate() {
            start.push(total);
            total += r - f + 1;
        }
        start.push(total);
        let mut env = vec![0.0; total];
        for (&(i, j), m) in &self.blocks {
            let (pi, pj) = (position[i], position[j]);
            for (a, row) in m.iter().enumerate() {
                for (b, v) in row.iter().enumerate() {
                    // Entry (3i + a, 3j + b) of H, placed at the permuted row and column.
                    let (r, c) = (3 * pi + a, 3 * pj + b);
                    let (r, c) = if r >= c { (r, c) } else { (c, r) };
                    if i == j && 3 * pi + a < 3 * pj + b {
                        continue; // a diagonal block's upper half is its lower half
                    }
                    env[start[r] + c - first[r]] += v;
                }
            }
        }
        // Cholesky in place: L's rows have the same envelope.
        for r in 0..size {
            for c in first[r]..=r {
                let from = first[r].max(first[c]);
                let mut s = env[start[r] + c - first[r]];
                for k in from..c {
                    s -= env[start[r] + k - first[r]] * env[start[c] + k - first[c]];
                }
                if c == r {
                    if s <= 0.0 || !s.is_finite() {
                        return None;
                    }
                    env[start[r] + c - first[r]] = s.sqrt();
                } else {
                    env[start[r] + c - first[r]] = s / env[start[c] + c - first[c]];
                }
            }
        }
        let at = |r: usize, c: usize| env[start[r] + c - first[r]];
        // Forward, L y = P rhs; then back, Lᵀ x = y.
        let mut y = vec![0.0; size];
        for (p, &b) in order.iter().enumerate() {
            y[3 * p..3 * p + 3].copy_from_slice(&rhs[3 * b..3 * b + 3]);
        }
        for r in 0..size {
            let mut s = y[r];
            for (k, yk) in y.iter().enumerate().take(r).skip(first[r]) {
                s -= at(r, k) * yk;
            }
            y[r] = s / at(r, r);
        }
        for r in (0..size).rev() {
            y[r] /= at(r, r);
            let yr = y[r];
            for (k, yk) in y.iter_mut().enumerate().take(r).skip(first[r]) {
                *yk -= at(r, k) * yr;
            }
        }
        let mut x = vec![0.0; size];
        for (p, &b) in order.iter().enumerate() {
            x[3 * b..3 * b + 3].copy_from_slice(&y[3 * p..3 * p + 3]);
        }
        Some(x)
    }

    /// Reverse Cuthill–McKee on the blocks' graph: breadth first from a least-connected
    /// block, neighbours by degree then number, reversed. Every block appears once.
    fn ordering(&self) -> Vec<usize> {
        let mut neighbours = vec![Vec::new(); self.n];
        for &(i, j) in self.blocks.keys() {
            if i != j {
                neighbours[i].push(j);
                neighbours[j].push(i);
            }
        }
        let degree: Vec<usize> = neighbours.iter().map(Vec::len).collect();
        for list in &mut neighbours {
            list.sort_by_key(|&b| (degree[b], b));
        }
        let mut seen = vec![false; self.n];
        let mut order = Vec::with_capacity(self.n);
        while order.len() < self.n {
            let Some(root) = (0..self.n)
                .filter(|&b| !seen[b])
                .min_by_key(|&b| (degree[b], b))
            else {
                break;
            };
            seen[root] = true;
            let mut head = order.len();
            order.push(root);
            while head < order.len() {
                let b = order[head];
                head += 1;
                for &nb in &neighbours[b] {
                    if !seen[nb] {
                        seen[nb] = true;
                        order.push(nb);
                    }
                }
            }
        }
        order.reverse();
        order
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of blocks with one long-range coupling, checked against the product.
    #[test]
    fn a_chain_with_a_loop_is_solved() {
        let n = 30;
        let mut h = BlockSystem::new(n);
        let eye = |s: f64| [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]];
        let couple = [[-1.0, 0.2, 0.0], [0.1, -1.0, 0.0], [0.0, 0.3, -1.0]];
        for i in 0..n {
            h.add(i, i, &eye(6.0));
            if i + 1 < n {
                h.add(i + 1, i, &couple);
            }
        }
        h.add(n - 1, 0, &couple);
        let x: Vec<f64> = (0..3 * n).map(|k| (k as f64 * 0.37).sin()).collect();
        // rhs = H x, from the blocks (mirrored).
        let mut rhs = vec![0.0; 3 * n];
        for (&(i, j), m) in &h.blocks {
            for a in 0..3 {
                for b in 0..3 {
                    rhs[3 * i + a] += m[a][b] * x[3 * j + b];
                    if i != j {
                        rhs[3 * j + b] += m[a][b] * x[3 * i + a];
                    }
                }
            }
        }
        let solved = h.solve(&rhs).expect("positive definite");
        for (a, b) in solved.iter().zip(&x) {
            assert!((a - b).abs() < 1e-9, "{a} against {b}");
        }
    }

    #[test]
    fn a_singular_matrix_is_refused() {
        let mut h = BlockSystem::new(2);
        h.add(0, 0, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert!(h.solve(&[1.0; 6]).is_none());
        assert!(h.solve(&[1.0; 3]).is_none(), "the wrong length");
    }
}
