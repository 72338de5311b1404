//! The study's statistics, as the paper ran them: a linear mixed model with a random
//! intercept per participant for the continuous measures (REML; Wald z tests of the
//! fixed effects), Kruskal–Wallis for the collision counts with pairwise Mann–Whitney U
//! tests, and Bonferroni's correction of pairwise p values. The distributions are statrs'.
//! The unit tests check each against reference values from SciPy 1.x and statsmodels'
//! `MixedLM` on a fixed small dataset (the script is in the test).

use nalgebra::{DMatrix, DVector};
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

/// Two-sided p value of a standard normal z.
fn p_normal(z: f64) -> f64 {
    let n = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!("a valid normal"));
    (2.0 * n.sf(z.abs())).min(1.0)
}

fn p_chi2(x: f64, df: f64) -> f64 {
    ChiSquared::new(df).map_or(f64::NAN, |c| c.sf(x))
}

/// Bonferroni's correction of one of `m` p values.
pub fn bonferroni(p: f64, m: usize) -> f64 {
    (p * m as f64).min(1.0)
}

/// Mid-ranks (1-based) of all values, and Σ(t³ − t) over groups of ties.
fn ranks(values: &[f64]) -> (Vec<f64>, f64) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut rank = vec![0.0; values.len()];
    let mut ties = 0.0;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && values[order[j + 1]] == values[order[i]] {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            rank[k] = mid;
        }
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    (rank, ties)
}

/// Kruskal–Wallis H (tie-corrected), its degrees of freedom and p value; None with fewer
/// than two non-empty groups or all values equal.
pub fn kruskal_wallis(groups: &[Vec<f64>]) -> Option<(f64, usize, f64)> {
    let groups: Vec<&Vec<f64>> = groups.iter().filter(|g| !g.is_empty()).collect();
    if groups.len() < 2 {
        return None;
    }
    let all: Vec<f64> = groups.iter().flat_map(|g| g.iter().copied()).collect();
    let n = all.len() as f64;
    let (rank, ties) = ranks(&all);
    let correction = 1.0 - ties / (n * n * n - n);
    if correction <= 0.0 {
        return None;
    }
    let mut at = 0;
    let mut sum = 0.0;
    for g in &groups {
        let r: f64 = rank[at..at + g.len()].iter().sum();
        sum += r * r / g.len() as f64;
        at += g.len();
    }
    let h = (12.0 / (n * (n + 1.0)) * sum - 3.0 * (n + 1.0)) / correction;
    let df = groups.len() - 1;
    Some((h, df, p_chi2(h, df as f64)))
}

/// Mann–Whitney U (of `x`), z and two-sided p by the normal approximation with
/// continuity and tie corrections (SciPy's `method="asymptotic"`); None when either is
/// empty or all values are equal.
pub fn mann_whitney(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64)> {
    let (n1, n2) = (x.len() as f64, y.len() as f64);
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let all: Vec<f64> = x.iter().chain(y).copied().collect();
    let (rank, ties) = ranks(&all);
    let r1: f64 = rank[..x.len()].iter().sum();
    let u1 = r1 - n1 * (n1 + 1.0) / 2.0;
    let u = u1.max(n1 * n2 - u1);
    let n = n1 + n2;
    let var = n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)));
    if var <= 0.0 {
        return None;
    }
    let z = (u - n1 * n2 / 2.0 - 0.5) / var.sqrt();
    Some((u1, z, p_normal(z)))
}

/// A fitted random-intercept model: y = Xβ + u(group) + ε, the first level the reference.
#[derive(Debug, Clone)]
pub struct MixedModel {
    /// Intercept (the reference level's mean), then each other level's difference to it.
    pub beta: Vec<f64>,
    /// Covariance of `beta`.
    pub cov: DMatrix<f64>,
    /// Residual variance σ² and the groups' variance τ².
    pub sigma2: f64,
    pub tau2: f64,
    pub levels: usize,
}

/// The REML profile of γ = τ²/σ²: −2 × restricted log-likelihood (without constants),
/// with the GLS β, (X'V⁻¹X)⁻¹ and r'V⁻¹r at that γ.
fn reml(
    y: &[f64],
    x: &DMatrix<f64>,
    groups: &[Vec<usize>],
    gamma: f64,
) -> Option<(f64, DVector<f64>, DMatrix<f64>, f64)> {
    let (n, p) = x.shape();
    // V⁻¹ = blockdiag(I − γ/(1 + γ nᵢ) J) times a vector, and log|V|.
    let vinv = |v: &DVector<f64>| -> DVector<f64> {
        let mut out = v.clone();
        for g in groups {
            let c = gamma / (1.0 + gamma * g.len() as f64);
            let s: f64 = g.iter().map(|&i| v[i]).sum();
            for &i in g {
                out[i] -= c * s;
            }
        }
        out
    };
    let logdet_v: f64 = groups
        .iter()
        .map(|g| (1.0 + gamma * g.len() as f64).ln())
        .sum();
    let yv = DVector::from_column_slice(y);
    let mut vx = DMatrix::zeros(n, p);
    for j in 0..p {
        vx.set_column(j, &vinv(&x.column(j).into_owned()));
    }
    let xtvx = x.transpose() * &vx;
    let xtvx_inv = xtvx.clone().try_inverse()?;
    let beta = &xtvx_inv * (vx.transpose() * &yv);
    let r = &yv - x * &beta;
    let rvr = r.dot(&vinv(&r));
    if rvr <= 0.0 || n <= p {
        return None;
    }
    let logdet_xtvx = xtvx.determinant().ln();
    let m2ll = logdet_v + logdet_xtvx + (n - p) as f64 * rvr.ln();
    Some((m2ll, beta, xtvx_inv, rvr))
}

/// Fits `y` by level (0..levels) with a random intercept per group, by REML. None when
/// the design cannot be estimated (a level without data, too few observations).
pub fn mixed_model(
    y: &[f64],
    level: &[usize],
    group: &[usize],
    levels: usize,
) -> Option<MixedModel> {
    let n = y.len();
    if n != level.len() || n != group.len() || levels < 1 || n <= levels {
        return None;
    }
    let mut x = DMatrix::zeros(n, levels);
    for (i, &l) in level.iter().enumerate() {
        x[(i, 0)] = 1.0;
        if l >= levels {
            return None;
        }
        if l > 0 {
            x[(i, l)] = 1.0;
        }
    }
    let mut ids: Vec<usize> = group.to_vec();
    ids.sort_unstable();
    ids.dedup();
    let groups: Vec<Vec<usize>> = ids
        .iter()
        .map(|id| (0..n).filter(|&i| group[i] == *id).collect())
        .collect();
    // Golden-section search on log γ, and the boundary γ = 0.
    let f = |lg: f64| reml(y, &x, &groups, lg.exp()).map_or(f64::INFINITY, |r| r.0);
    let (mut a, mut b) = (-15.0f64, 8.0f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..200 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
        if b - a < 1e-10 {
            break;
        }
    }
    let interior = (0.5 * (a + b)).exp();
    let gamma = match (reml(y, &x, &groups, 0.0), reml(y, &x, &groups, interior)) {
        (Some(zero), Some(inner)) if zero.0 <= inner.0 => 0.0,
        (_, Some(_)) => interior,
        (Some(_), None) => 0.0,
        (None, None) => return None,
    };
    let (_, beta, xtvx_inv, rvr) = reml(y, &x, &groups, gamma)?;
    let sigma2 = rvr / (n - levels) as f64;
    Some(MixedModel {
        beta: beta.iter().copied().collect(),
        cov: xtvx_inv * sigma2,
        sigma2,
        tau2: gamma * sigma2,
        levels,
    })
}

impl MixedModel {
    /// Level `b` minus level `a`: the difference, its standard error, z and p.
    pub fn contrast(&self, a: usize, b: usize) -> (f64, f64, f64, f64) {
        let mut c = DVector::zeros(self.levels);
        if b > 0 {
            c[b] += 1.0;
        }
        if a > 0 {
            c[a] -= 1.0;
        }
        let diff: f64 = c.iter().zip(&self.beta).map(|(c, b)| c * b).sum();
        let se = (c.transpose() * &self.cov * &c)[(0, 0)].max(0.0).sqrt();
        let z = if se > 0.0 { diff / se } else { f64::NAN };
        (diff, se, z, if se > 0.0 { p_normal(z) } else { f64::NAN })
    }

    /// The Wald χ² that every level has the same mean, its degrees of freedom and p.
    pub fn wald_levels(&self) -> Option<(f64, usize, f64)> {
        let k = self.levels - 1;
        if k == 0 {
            return None;
        }
        let b = DVector::from_iterator(k, self.beta[1..].iter().copied());
        let v = self.cov.view((1, 1), (k, k)).into_owned().try_inverse()?;
        let chi2 = (b.transpose() * v * &b)[(0, 0)];
        Some((chi2, k, p_chi2(chi2, k as f64)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-12)
    }

    #[test]
    fn kruskal_wallis_and_mann_whitney_match_scipy() {
        let g = vec![
            vec![0.0, 1.0, 1.0, 2.0, 0.0, 3.0],
            vec![2.0, 4.0, 3.0, 5.0, 1.0, 4.0],
            vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0],
        ];
        let (h, df, p) = kruskal_wallis(&g).unwrap();
        assert_eq!(df, 2);
        assert!(close(h, REF_KW_H, 1e-6), "H = {h}");
        assert!(close(p, REF_KW_P, 1e-6), "p = {p}");
        let (u, _, p) = mann_whitney(&g[0], &g[1]).unwrap();
        assert_eq!(u, REF_MW_U);
        assert!(close(p, REF_MW_P, 1e-6), "p = {p}");
        assert!(kruskal_wallis(&[vec![1.0, 1.0], vec![1.0]]).is_none());
        assert_eq!(bonferroni(0.02, 3), 0.06);
        assert_eq!(bonferroni(0.5, 3), 1.0);
    }

    #[test]
    fn the_mixed_model_matches_statsmodels() {
        let (y, level, group) = reference_data();
        let m = mixed_model(&y, &level, &group, 3).unwrap();
        for (k, (b, r)) in m.beta.iter().zip(REF_FE).enumerate() {
            assert!(close(*b, r, 1e-5), "beta[{k}] = {b}, statsmodels {r}");
        }
        for (k, reference) in REF_SE.iter().enumerate() {
            let se = m.cov[(k, k)].sqrt();
            // Ours are σ²(X'V⁻¹X)⁻¹, as lme4's vcov(); statsmodels takes its standard
            // errors from the Hessian of its likelihood: within 0.4 % here.
            assert!(
                close(se, *reference, 5e-3),
                "se[{k}] = {se}, statsmodels {reference}"
            );
        }
        assert!(close(m.sigma2, REF_SCALE, 1e-4), "scale {}", m.sigma2);
        assert!(close(m.tau2, REF_GROUP_VAR, 1e-3), "group var {}", m.tau2);
        let (diff, _, z, p) = m.contrast(0, 1);
        assert!(close(diff, REF_FE[1], 1e-5));
        assert!(close(z, REF_FE[1] / REF_SE[1], 5e-3), "z {z}");
        // A p of 5e-12 moves with the third digit of z: the same order of magnitude.
        assert!(
            p > 0.5 * REF_P1 && p < 2.0 * REF_P1,
            "p {p}, statsmodels {REF_P1}"
        );
        let (chi2, df, p_all) = m.wald_levels().unwrap();
        assert_eq!(df, 2);
        assert!(chi2 > 40.0 && p_all < 1e-9, "{chi2} {p_all}");
    }

    fn reference_data() -> (Vec<f64>, Vec<usize>, Vec<usize>) {
        let mut y = Vec::new();
        let mut level = Vec::new();
        let mut group = Vec::new();
        for (p, rows) in REF_DATA.iter().enumerate() {
            for &(l, v) in *rows {
                y.push(v);
                level.push(l);
                group.push(p);
            }
        }
        (y, level, group)
    }

    // Reference values, from SciPy 1.17.1 and statsmodels 0.15.0:
    //
    //   from scipy import stats; import pandas as pd, statsmodels.formula.api as smf
    //   g = [[0,1,1,2,0,3], [2,4,3,5,1,4], [0,0,1,0,0,1]]
    //   stats.kruskal(*g)                                      # H, p
    //   stats.mannwhitneyu(g[0], g[1], method="asymptotic")    # U, p
    //   df = pd.DataFrame(REF_DATA as rows (participant, level, y), columns=["p", "l", "y"])
    //   m = smf.mixedlm("y ~ C(l)", df, groups=df["p"]).fit(reml=True)
    //   m.fe_params, m.bse_fe, m.scale, m.cov_re, m.pvalues
    //
    // The data: 5 participants × 3 levels × 2 repetitions, one trial left out (participant
    // 4, level 0), so the design is unbalanced as a study with an excluded trial is.
    const REF_KW_H: f64 = 9.641419685327481;
    const REF_KW_P: f64 = 0.008061063021280844;
    const REF_MW_U: f64 = 5.0;
    const REF_MW_P: f64 = 0.04233644912821505;
    const REF_DATA: &[&[(usize, f64)]] = &[
        &[
            (0, 82.83),
            (0, 100.67),
            (1, 76.76),
            (1, 77.45),
            (2, 79.87),
            (2, 69.04),
        ],
        &[
            (0, 83.88),
            (0, 109.01),
            (1, 72.43),
            (1, 68.96),
            (2, 70.38),
            (2, 68.06),
        ],
        &[
            (0, 83.43),
            (0, 88.67),
            (1, 66.35),
            (1, 73.53),
            (2, 67.58),
            (2, 68.92),
        ],
        &[(0, 99.45), (1, 75.15), (1, 77.09), (2, 82.43), (2, 90.79)],
        &[
            (0, 87.46),
            (0, 94.94),
            (1, 65.6),
            (1, 69.17),
            (2, 77.22),
            (2, 75.4),
        ],
    ];
    const REF_FE: [f64; 3] = [92.78680743563984, -20.53780743563985, -17.817807435639843];
    const REF_SE: [f64; 3] = [2.7505330618076758, 2.9844500867870893, 2.9844500867870893];
    const REF_SCALE: f64 = 41.694335518119345;
    const REF_GROUP_VAR: f64 = 14.139616776927902;
    const REF_P1: f64 = 5.918181678563033e-12;
}
