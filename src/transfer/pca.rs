//! Principal component analysis of feature vectors, for the kd-tree search's
//! low-dimensional projection and for the garment file's optional PCA
//! payload.
//!
//! Fitting uses the cyclic Jacobi eigenvalue method on the covariance matrix:
//! at 60 dimensions it converges in a few sweeps and needs no linear-algebra
//! crate. Projection allocates nothing.

/// A fitted projection from `dim_in` to `dim_out` dimensions.
#[derive(Clone, Debug, PartialEq)]
pub struct Pca {
    pub dim_in: usize,
    pub dim_out: usize,
    /// Mean of the data, `dim_in` values.
    pub mean: Vec<f32>,
    /// Principal axes, `dim_out` rows of `dim_in` values, by decreasing variance.
    pub basis: Vec<f32>,
    /// Variance along each axis, `dim_out` values.
    pub variance: Vec<f32>,
}

/// Why a serialized PCA payload was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PcaError {
    #[error("PCA payload too short")]
    Truncated,
    #[error("PCA payload dimensions {dim_in} -> {dim_out} are invalid")]
    BadDims { dim_in: usize, dim_out: usize },
    #[error("PCA payload has non-finite values")]
    NotFinite,
}

impl Pca {
    /// Fits a PCA to `data` (`n * dim_in` values, row-major), keeping
    /// `dim_out` axes. `weights` (length `dim_in`, or empty for all ones) scale
    /// each input dimension before fitting and projecting.
    pub fn fit(data: &[f32], dim_in: usize, dim_out: usize) -> Pca {
        assert!(dim_in > 0 && dim_out > 0 && dim_out <= dim_in);
        let n = data.len() / dim_in;
        let mut mean = vec![0f64; dim_in];
        for row in data.chunks_exact(dim_in) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v as f64;
            }
        }
        for m in &mut mean {
            *m /= n.max(1) as f64;
        }
        let mut cov = vec![0f64; dim_in * dim_in];
        let mut centred = vec![0f64; dim_in];
        for row in data.chunks_exact(dim_in) {
            for i in 0..dim_in {
                centred[i] = row[i] as f64 - mean[i];
            }
            for i in 0..dim_in {
                let ci = centred[i];
                for j in i..dim_in {
                    cov[i * dim_in + j] += ci * centred[j];
                }
            }
        }
        for i in 0..dim_in {
            for j in i..dim_in {
                let v = cov[i * dim_in + j] / (n.max(2) - 1) as f64;
                cov[i * dim_in + j] = v;
                cov[j * dim_in + i] = v;
            }
        }
        let (evals, evecs) = jacobi_eigen(&mut cov, dim_in);
        let mut order: Vec<usize> = (0..dim_in).collect();
        order.sort_by(|&a, &b| evals[b].total_cmp(&evals[a]));
        let mut basis = Vec::with_capacity(dim_out * dim_in);
        let mut variance = Vec::with_capacity(dim_out);
        for &k in order.iter().take(dim_out) {
            // Column k of evecs is the eigenvector; fix its sign for determinism.
            let col: Vec<f64> = (0..dim_in).map(|i| evecs[i * dim_in + k]).collect();
            let big = col
                .iter()
                .copied()
                .fold(0f64, |a, b| if b.abs() > a.abs() { b } else { a });
            let sign = if big < 0.0 { -1.0 } else { 1.0 };
            basis.extend(col.iter().map(|v| (v * sign) as f32));
            variance.push(evals[k].max(0.0) as f32);
        }
        Pca {
            dim_in,
            dim_out,
            mean: mean.iter().map(|&m| m as f32).collect(),
            basis,
            variance,
        }
    }

    /// Projects `x` (`dim_in` values) into `out` (`dim_out` values).
    #[inline]
    pub fn project(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.dim_in);
        for (o, axis) in out.iter_mut().zip(self.basis.chunks_exact(self.dim_in)) {
            let mut acc = 0f32;
            for ((&xi, &mi), &ai) in x.iter().zip(&self.mean).zip(axis) {
                acc += (xi - mi) * ai;
            }
            *o = acc;
        }
    }

    /// Fraction of the total variance the kept axes explain (needs the total).
    pub fn explained(&self, total_variance: f32) -> f32 {
        self.variance.iter().sum::<f32>() / total_variance.max(f32::MIN_POSITIVE)
    }

    /// Serializes as f32 values: `dim_in, dim_out` (as f32), mean, variance, basis.
    pub fn to_f32s(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(2 + self.dim_in + self.dim_out + self.basis.len());
        v.push(self.dim_in as f32);
        v.push(self.dim_out as f32);
        v.extend_from_slice(&self.mean);
        v.extend_from_slice(&self.variance);
        v.extend_from_slice(&self.basis);
        v
    }

    /// Parses what [`Pca::to_f32s`] wrote; checks sizes and finiteness.
    pub fn from_f32s(v: &[f32]) -> Result<Pca, PcaError> {
        if v.len() < 2 {
            return Err(PcaError::Truncated);
        }
        let (di, do_) = (v[0], v[1]);
        if !(di.fract() == 0.0
            && do_.fract() == 0.0
            && di >= 1.0
            && do_ >= 1.0
            && do_ <= di
            && di <= 4096.0)
        {
            return Err(PcaError::BadDims {
                dim_in: di as usize,
                dim_out: do_ as usize,
            });
        }
        let (dim_in, dim_out) = (di as usize, do_ as usize);
        let need = 2 + dim_in + dim_out + dim_in * dim_out;
        if v.len() < need {
            return Err(PcaError::Truncated);
        }
        if !v[..need].iter().all(|x| x.is_finite()) {
            return Err(PcaError::NotFinite);
        }
        let mean = v[2..2 + dim_in].to_vec();
        let variance = v[2 + dim_in..2 + dim_in + dim_out].to_vec();
        let basis = v[2 + dim_in + dim_out..need].to_vec();
        Ok(Pca {
            dim_in,
            dim_out,
            mean,
            basis,
            variance,
        })
    }
}

/// Eigen-decomposition of a symmetric `n x n` matrix (destroyed) by cyclic
/// Jacobi rotations. Returns (eigenvalues, eigenvectors as columns).
fn jacobi_eigen(a: &mut [f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let mut off = 0f64;
        let mut diag = 0f64;
        for i in 0..n {
            diag += a[i * n + i] * a[i * n + i];
            for j in (i + 1)..n {
                off += a[i * n + j] * a[i * n + j];
            }
        }
        if off <= 1e-22 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let app = a[p * n + p];
                let aqq = a[q * n + q];
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[k * n + p];
                    let akq = a[k * n + q];
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[p * n + k];
                    let aqk = a[q * n + k];
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[k * n + p];
                    let vkq = v[k * n + q];
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_dominant_axes_and_round_trips() {
        // Points along (1, 1, 0) with large spread, (0, 0, 1) small, (1,-1,0) tiny.
        let mut data = Vec::new();
        let mut seed = 12345u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for _ in 0..2000 {
            let (a, b, c) = (rnd() * 10.0, rnd() * 2.0, rnd() * 0.1);
            data.extend_from_slice(&[a + c + 5.0, a - c, b]);
        }
        let p = Pca::fit(&data, 3, 2);
        let inv = 1.0 / 2f32.sqrt();
        assert!((p.basis[0] - inv).abs() < 1e-2 && (p.basis[1] - inv).abs() < 1e-2);
        assert!(p.basis[5].abs() > 0.99);
        assert!(p.variance[0] > p.variance[1]);
        let mut out = [0f32; 2];
        p.project(&[5.0, 0.0, 0.0], &mut out);
        assert!(out[0].abs() < 0.1, "{out:?}");
        let back = Pca::from_f32s(&p.to_f32s()).unwrap();
        assert_eq!(back, p);
        assert_eq!(Pca::from_f32s(&[3.0, 2.0, 1.0]), Err(PcaError::Truncated));
        assert!(Pca::from_f32s(&[3.0, 4.0]).is_err());
    }
}
