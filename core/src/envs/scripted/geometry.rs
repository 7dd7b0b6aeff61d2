//! Small 3-D and 6 × 6 linear algebra for the experts that solve the arm's kinematics
//! themselves (Kitchen): 3 × 3 rotation matrices (rows first), quaternions (w, x, y, z),
//! rotation vectors, and the inverse of a damped least-squares system. Imports nothing.

/// A 3 × 3 matrix, rows first.
pub type M3 = [[f64; 3]; 3];

/// A row-major 9-array (MuJoCo's `xmat`) as a matrix.
pub fn mat(x: &[f64; 9]) -> M3 {
    [[x[0], x[1], x[2]], [x[3], x[4], x[5]], [x[6], x[7], x[8]]]
}

/// Rotation matrix of a (w, x, y, z) quaternion (normalised first).
pub fn quat_mat(q: &[f64]) -> M3 {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// `a b`.
pub fn mm(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// `aᵀ`.
pub fn transpose(a: &M3) -> M3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

/// `a v`.
pub fn mv(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// `aᵀ v`.
pub fn mul_t(a: &M3, v: [f64; 3]) -> [f64; 3] {
    mv(&transpose(a), v)
}

/// `a + b`.
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Euclidean norm.
pub fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The rotation vector (axis · angle) of a rotation matrix.
pub fn rotvec(r: &M3) -> [f64; 3] {
    let c = ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let th = c.acos();
    if th < 1e-9 {
        return [0.0; 3];
    }
    let v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    let n = norm(v);
    if n < 1e-9 {
        // A half turn: the axis is the column of R + I with the largest norm.
        let cols = [0, 1, 2].map(|j| [0, 1, 2].map(|i| r[i][j] + if i == j { 1.0 } else { 0.0 }));
        let best = cols
            .iter()
            .max_by(|a, b| norm(**a).total_cmp(&norm(**b)))
            .copied()
            .unwrap_or([1.0, 0.0, 0.0]);
        let m = norm(best).max(1e-12);
        return best.map(|x| th * x / m);
    }
    v.map(|x| th * x / n)
}

/// The inverse of a symmetric positive definite 6 × 6 matrix, by Gauss–Jordan elimination
/// with partial pivoting (the damping keeps it well conditioned).
pub fn invert6(a: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    let mut m = [[0.0; 12]; 6];
    for i in 0..6 {
        m[i][..6].copy_from_slice(&a[i]);
        m[i][6 + i] = 1.0;
    }
    for col in 0..6 {
        let piv = (col..6)
            .max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs()))
            .unwrap_or(col);
        m.swap(col, piv);
        let d = m[col][col];
        for x in m[col].iter_mut() {
            *x /= d;
        }
        for row in 0..6 {
            if row != col {
                let f = m[row][col];
                if f != 0.0 {
                    let pivot_row = m[col];
                    for (x, px) in m[row].iter_mut().zip(pivot_row) {
                        *x -= f * px;
                    }
                }
            }
        }
    }
    let mut inv = [[0.0; 6]; 6];
    for i in 0..6 {
        inv[i].copy_from_slice(&m[i][6..]);
    }
    inv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotvec_matches_hand_values() {
        // 0.3 rad about z.
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let v = rotvec(&rz);
        assert!((v[2] - 0.3).abs() < 1e-12 && v[0].abs() < 1e-12 && v[1].abs() < 1e-12);
        // A half turn about x.
        let rx = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        let v = rotvec(&rx);
        assert!((v[0].abs() - std::f64::consts::PI).abs() < 1e-9, "{v:?}");
        assert_eq!(
            rotvec(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
            [0.0; 3]
        );
    }

    #[test]
    fn invert6_inverts() {
        // A = B Bᵀ + I for a fixed B: symmetric positive definite.
        let mut a = [[0.0; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..6)
                    .map(|k| {
                        (((i * 7 + k * 3) % 5) as f64 - 2.0) * (((j * 7 + k * 3) % 5) as f64 - 2.0)
                    })
                    .sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 };
            }
        }
        let inv = invert6(&a);
        for (i, row) in a.iter().enumerate() {
            for (j, want) in (0..6).map(|j| (j, if i == j { 1.0 } else { 0.0 })) {
                let x: f64 = (0..6).map(|k| row[k] * inv[k][j]).sum();
                assert!((x - want).abs() < 1e-10, "({i},{j}) {x}");
            }
        }
    }

    #[test]
    fn quat_mat_turns_by_the_quaternion() {
        // 90° about z: x → y.
        let h = std::f64::consts::FRAC_PI_4;
        let r = quat_mat(&[h.cos(), 0.0, 0.0, h.sin()]);
        let v = mv(&r, [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12);
    }
}
