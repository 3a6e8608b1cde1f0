//! The two small optimisation problems of teaching: the redundancy / margin LPs (good_lp
//! with the pure-Rust microlp) and the learner's max-margin QP (clarabel), polished
//! to the exact solution on its active set so results do not depend on solver noise.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use good_lp::{Expression, Solution, SolverModel, Variable, constraint, microlp, variable, variables};

fn linear(coeffs: &[f64], vars: &[Variable]) -> Expression {
    coeffs.iter().zip(vars).map(|(c, v)| *c * *v).sum()
}

/// `min target . w` s.t. `others_j . w >= 0`, `-1 <= w <= 1`. `None` when the solver fails.
pub fn min_over_cone(target: &[f64], others: &[&[f64]]) -> Option<f64> {
    let mut vars = variables!();
    let w: Vec<Variable> = (0..target.len()).map(|_| vars.add(variable().min(-1.0).max(1.0))).collect();
    let objective = linear(target, &w);
    let mut model = vars.minimise(objective.clone()).using(microlp);
    for d in others {
        model = model.with(constraint!(linear(d, &w) >= 0.0));
    }
    let sol = model.solve().ok()?;
    Some(sol.eval(&objective))
}

/// `max r` s.t. `d . w >= r` for every `d`, `-1 <= w <= 1`: the best margin any bounded
/// weight vector reaches, and that vector.
pub fn max_margin_lp(constraints: &[Vec<f64>], dim: usize) -> Option<(f64, Vec<f64>)> {
    let mut vars = variables!();
    let w: Vec<Variable> = (0..dim).map(|_| vars.add(variable().min(-1.0).max(1.0))).collect();
    let r = vars.add(variable().min(-2.0 * dim as f64).max(2.0 * dim as f64));
    let mut model = vars.maximise(r).using(microlp);
    for d in constraints {
        model = model.with(constraint!(linear(d, &w) - r >= 0.0));
    }
    let sol = model.solve().ok()?;
    Some((sol.value(r), w.iter().map(|v| sol.value(*v)).collect()))
}

/// `argmin |w|^2` s.t. `d . w >= 1` for every `d`. `None` when infeasible or the solver fails.
pub fn min_norm_qp(constraints: &[Vec<f64>], dim: usize) -> Option<Vec<f64>> {
    if constraints.is_empty() {
        return Some(vec![0.0; dim]);
    }
    let m = constraints.len();
    let p = CscMatrix::identity(dim);
    let q = vec![0.0; dim];
    // Clarabel's form is A x + s = b, s >= 0; here A = -D and b = -1.
    let mut colptr = Vec::with_capacity(dim + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..dim {
        for (i, d) in constraints.iter().enumerate() {
            if d[j] != 0.0 {
                rowval.push(i);
                nzval.push(-d[j]);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, dim, colptr, rowval, nzval);
    let b = vec![-1.0; m];
    let cones = [NonnegativeConeT(m)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        _ => return None,
    }
    let approx = solver.solution.x.clone();
    Some(polish(constraints, &approx).unwrap_or(approx))
}

/// The exact minimum-norm point on the constraints active at `approx`: `w = A^T (A A^T)^-1 1`.
/// Accepted only when it is feasible and agrees with the interior-point answer.
fn polish(constraints: &[Vec<f64>], approx: &[f64]) -> Option<Vec<f64>> {
    let active: Vec<&Vec<f64>> =
        constraints.iter().filter(|d| crate::game::dot(d, approx) - 1.0 < 1e-5).collect();
    if active.is_empty() {
        return None;
    }
    let n = active.len();
    let mut gram = vec![vec![0.0; n + 1]; n];
    for i in 0..n {
        for j in 0..n {
            gram[i][j] = crate::game::dot(active[i], active[j]);
        }
        gram[i][n] = 1.0;
    }
    let lambda = solve_consistent(gram)?;
    let dim = approx.len();
    let mut w = vec![0.0; dim];
    for (l, d) in lambda.iter().zip(&active) {
        for k in 0..dim {
            w[k] += l * d[k];
        }
    }
    let feasible = constraints.iter().all(|d| crate::game::dot(d, &w) >= 1.0 - 1e-9);
    let close = w.iter().zip(approx).all(|(a, b)| (a - b).abs() < 1e-4);
    (feasible && close).then_some(w)
}

/// Gaussian elimination with partial pivoting on an augmented matrix; dependent rows (a
/// duplicated or combined constraint) get a zero multiplier when they are consistent.
fn solve_consistent(mut m: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let n = m.len();
    let mut pivot_col_of_row = vec![usize::MAX; n];
    let mut row = 0;
    for col in 0..n {
        let (best, val) = (row..n).map(|r| (r, m[r][col].abs())).fold((row, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        if val < 1e-12 {
            continue;
        }
        m.swap(row, best);
        let p = m[row][col];
        for r in 0..n {
            if r != row {
                let f = m[r][col] / p;
                if f != 0.0 {
                    for c in col..=n {
                        m[r][c] -= f * m[row][c];
                    }
                }
            }
        }
        pivot_col_of_row[row] = col;
        row += 1;
        if row == n {
            break;
        }
    }
    let mut x = vec![0.0; n];
    for r in 0..n {
        let c = pivot_col_of_row[r];
        if c == usize::MAX {
            if m[r][n].abs() > 1e-8 {
                return None;
            }
        } else {
            x[c] = m[r][n] / m[r][c];
        }
    }
    Some(x)
}

pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_norm_point_of_two_halfspaces() {
        // d1 = (1, 0), d2 = (0, 1): the minimum-norm point with d.w >= 1 is (1, 1).
        let w = min_norm_qp(&[vec![1.0, 0.0], vec![0.0, 1.0]], 2).unwrap();
        assert!((w[0] - 1.0).abs() < 1e-12 && (w[1] - 1.0).abs() < 1e-12, "{w:?}");
    }

    #[test]
    fn min_norm_ignores_slack_constraint() {
        // 0.5 w0 >= 1 forces w0 >= 2; then (1,1)/sqrt2 . (2, 0) = 1.41 >= 1 is slack.
        let s = 0.5f64.sqrt();
        let w = min_norm_qp(&[vec![s, s], vec![0.5, 0.0]], 2).unwrap();
        assert!((w[0] - 2.0).abs() < 1e-12 && w[1].abs() < 1e-12, "{w:?}");
    }

    #[test]
    fn infeasible_qp_is_none_and_lp_margin_is_zero() {
        let c = vec![vec![1.0, 0.0], vec![-1.0, 0.0]];
        assert!(min_norm_qp(&c, 2).is_none());
        let (r, _) = max_margin_lp(&c, 2).unwrap();
        assert!(r.abs() < 1e-9);
    }

    #[test]
    fn redundant_constraint_detected() {
        // With w1 >= 0 and w2 >= 0, w1 + w2 >= 0 follows: its minimum is 0.
        let a = [1.0, 0.0];
        let b = [0.0, 1.0];
        let c = [1.0, 1.0];
        assert!(min_over_cone(&c, &[&a, &b]).unwrap() >= -1e-7);
        assert!(min_over_cone(&a, &[&c]).unwrap() < -0.5);
    }
}
