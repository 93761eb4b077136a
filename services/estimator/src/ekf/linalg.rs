//! Small linear algebra of the filter: the squared Mahalanobis distance and inverse of a
//! 2x2 covariance, and the O(n^2) Joseph-form covariance update shared by the landmark
//! update and the pose fusion.

use nalgebra::{DMatrix, Matrix2, Vector2};

/// v^T S^-1 v for a symmetric positive-definite 2x2 S; `None` otherwise.
pub(super) fn mahalanobis2(v: Vector2<f64>, s: Matrix2<f64>) -> Option<f64> {
    let inv = spd_inverse2(s)?;
    let d2 = v.dot(&(inv * v));
    d2.is_finite().then_some(d2)
}

/// Inverse of a symmetric positive-definite 2x2 matrix; `None` if it is not one.
pub(super) fn spd_inverse2(s: Matrix2<f64>) -> Option<Matrix2<f64>> {
    let (a, b, d) = (s[(0, 0)], 0.5 * (s[(0, 1)] + s[(1, 0)]), s[(1, 1)]);
    let det = a * d - b * b;
    if !(a > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let inv = Matrix2::new(d / det, -b / det, -b / det, a / det);
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// The Joseph-form covariance update (I - K H) P (I - K H)^T + K R K^T, expanded as
/// P - K B - B^T K^T + K S K^T with B = H P = (P H^T)^T and S = H P H^T + R, which is the
/// same matrix for any gain K (not only the optimal one, so it keeps the Joseph form's
/// first-order insensitivity to gain round-off) and costs O(n^2 D) instead of O(n^3).
/// `gain` = K, `pht` = P H^T, `gain_l` = G = K L with S = L L^T (so K S K^T = G G^T), rows,
/// first `D` components used. Entry (i, j) is P_ij - (K_i.B_j + K_j.B_i) + G_i.G_j: every
/// term is exactly symmetric in floating point (a sum of two numbers commutes, a dot product
/// of the same pairs is the same), so P stays exactly symmetric while whole columns are
/// written contiguously. Returns false, and changes nothing, if an input is not finite; with
/// finite inputs and a finite P the result can only overflow where the diagonal does
/// (|P_ij| <= sqrt(P_ii P_jj) for a positive semi-definite P), which `check_blocks` catches.
pub(super) fn joseph_update<const D: usize>(
    p: &mut DMatrix<f64>,
    n: usize,
    gain: &[[f64; 3]],
    pht: &[[f64; 3]],
    gain_l: &[[f64; 3]],
    soa: &mut [f64],
) -> bool {
    let (gain, pht, gain_l) = (&gain[..n], &pht[..n], &gain_l[..n]);
    let inputs_finite = [gain, pht, gain_l]
        .iter()
        .all(|rows| rows.iter().all(|r| r[..D].iter().all(|v| v.is_finite())));
    if !inputs_finite {
        return false;
    }
    // Components into contiguous arrays: [k_0.., k_1.., k_2.., b_0.., ..., g_2..].
    let dim = soa.len() / 9;
    for (c, rows) in [gain, pht, gain_l].into_iter().enumerate() {
        for d in 0..D {
            let dst = &mut soa[(3 * c + d) * dim..(3 * c + d) * dim + n];
            for (x, r) in dst.iter_mut().zip(rows) {
                *x = r[d];
            }
        }
    }
    let part = |c: usize, d: usize| &soa[(3 * c + d) * dim..(3 * c + d) * dim + n];
    let k: [&[f64]; 3] = [part(0, 0), part(0, 1), part(0, 2)];
    let b: [&[f64]; 3] = [part(1, 0), part(1, 1), part(1, 2)];
    let g: [&[f64]; 3] = [part(2, 0), part(2, 1), part(2, 2)];
    let stride = p.nrows();
    let data = p.as_mut_slice();
    for j in 0..n {
        let (mut kj, mut bj, mut gj) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for d in 0..D {
            kj[d] = k[d][j];
            bj[d] = b[d][j];
            gj[d] = g[d][j];
        }
        let column = &mut data[j * stride..j * stride + n];
        // (u, w, q) for (i, j) are (w, u, q) for (j, i): P stays exactly symmetric.
        if D == 2 {
            let rows = column
                .iter_mut()
                .zip(k[0].iter().zip(k[1]))
                .zip(b[0].iter().zip(b[1]))
                .zip(g[0].iter().zip(g[1]));
            for (((pij, (k0, k1)), (b0, b1)), (g0, g1)) in rows {
                let u = k0 * bj[0] + k1 * bj[1];
                let w = kj[0] * b0 + kj[1] * b1;
                let q = g0 * gj[0] + g1 * gj[1];
                *pij = *pij - (u + w) + q;
            }
        } else {
            for (i, pij) in column.iter_mut().enumerate() {
                let (mut u, mut w, mut q) = (0.0, 0.0, 0.0);
                for d in 0..D {
                    u += k[d][i] * bj[d];
                    w += kj[d] * b[d][i];
                    q += g[d][i] * gj[d];
                }
                *pij = *pij - (u + w) + q;
            }
        }
    }
    true
}
