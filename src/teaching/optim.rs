//! The two small optimisation problems of teaching: the redundancy LP of the BEC target
//! (good_lp with the pure-Rust microlp, clarabel as the second method) and the learner's
//! soft-margin QP (clarabel on the primal, then on the dual), polished to
//! the exact solution on its active set so results do not depend on solver noise.
//!
//! A solver that does not report "solved" never yields a number: each problem is retried
//! with another scaling or method, and failing that the caller gets a `SolverFailure`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use good_lp::{Expression, Solution, SolverModel, Variable, constraint, microlp, variable, variables};

/// The price of one unit of slack in the learner's objective (SPEC 2.5).
pub const SLACK_PENALTY: f64 = 1000.0;

/// The learner's QP failed with every method; the text says how each one failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the learner's soft-margin QP failed with every method ({0})")]
pub struct SolverFailure(pub String);

fn linear(coeffs: &[f64], vars: &[Variable]) -> Expression {
    coeffs.iter().zip(vars).map(|(c, v)| *c * *v).sum()
}

/// `min target . w` s.t. `others_j . w >= 0`, `-1 <= w <= 1`: microlp, then clarabel.
/// The feasible set always holds `w = 0` and is bounded, so a failure is the solvers'.
pub fn min_over_cone(target: &[f64], others: &[&[f64]]) -> Result<f64, String> {
    min_over_cone_microlp(target, others).or_else(|e1| min_over_cone_clarabel(target, others).map_err(|e2| format!("microlp: {e1}; clarabel: {e2}")))
}

fn min_over_cone_microlp(target: &[f64], others: &[&[f64]]) -> Result<f64, String> {
    let mut vars = variables!();
    let w: Vec<Variable> = (0..target.len()).map(|_| vars.add(variable().min(-1.0).max(1.0))).collect();
    let objective = linear(target, &w);
    let mut model = vars.minimise(objective.clone()).using(microlp);
    for d in others {
        model = model.with(constraint!(linear(d, &w) >= 0.0));
    }
    let sol = model.solve().map_err(|e| e.to_string())?;
    Ok(sol.eval(&objective))
}

/// Columns of a dense matrix given by rows, as clarabel's compressed sparse columns.
fn csc(rows: &[Vec<f64>], ncols: usize) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(ncols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..ncols {
        for (i, r) in rows.iter().enumerate() {
            if r[j] != 0.0 {
                rowval.push(i);
                nzval.push(r[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), ncols, colptr, rowval, nzval)
}

fn settings(equilibrate: bool) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .max_iter(400)
        .equilibrate_enable(equilibrate)
        .build()
        .expect("valid clarabel settings")
}

/// Runs clarabel and returns `x` only when it reports the problem solved.
fn clarabel_solve(p: &CscMatrix<f64>, q: &[f64], a: &CscMatrix<f64>, b: &[f64], equilibrate: bool) -> Result<Vec<f64>, String> {
    let cones = [NonnegativeConeT(b.len())];
    let mut solver = DefaultSolver::new(p, q, a, b, &cones, settings(equilibrate)).map_err(|e| format!("{e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved => Ok(solver.solution.x.clone()),
        other => Err(format!("{other:?}")),
    }
}

fn min_over_cone_clarabel(target: &[f64], others: &[&[f64]]) -> Result<f64, String> {
    let n = target.len();
    // Rows: -d_j . w <= 0, then w <= 1 and -w <= 1.
    let mut rows: Vec<Vec<f64>> = others.iter().map(|d| d.iter().map(|x| -x).collect()).collect();
    for sign in [1.0, -1.0] {
        for i in 0..n {
            let mut r = vec![0.0; n];
            r[i] = sign;
            rows.push(r);
        }
    }
    let mut b = vec![0.0; others.len()];
    b.extend(std::iter::repeat_n(1.0, 2 * n));
    let p = CscMatrix::zeros((n, n));
    let mut last = String::new();
    for equilibrate in [true, false] {
        match clarabel_solve(&p, target, &csc(&rows, n), &b, equilibrate) {
            Ok(x) => return Ok(crate::game::dot(target, &x)),
            Err(e) => last = e,
        }
    }
    Err(last)
}

/// The learner's weights before normalisation, at the certified optimum of its program.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftMargin {
    pub w: Vec<f64>,
    /// `sum_i max(0, 1 - d_i . w)`: 0 where a hard margin exists.
    pub slack: f64,
    /// `|w|^2 + SLACK_PENALTY * slack`: the program's optimal value.
    pub objective: f64,
}

/// Directions (unit vectors) and objectives of the two methods must agree this closely.
const AGREEMENT: f64 = 1e-6;

/// `argmin |w|^2 + SLACK_PENALTY * sum xi` s.t. `d_i . w >= 1 - xi_i`, `xi >= 0` (SPEC 2.5).
/// Unique in `w` and always feasible. Solved twice, as two different programs: the primal in
/// `(w, xi)` by clarabel (as posed, rescaled, without equilibration), and the dual in the
/// multipliers (clarabel, then exact coordinate descent). Each answer counts only once it passes
/// every optimality condition of the program on its active set ([`certify`]); the two must
/// then agree within 1e-6, or the answer is a `SolverFailure`, never a number.
///
/// The caller passes each constraint once: a duplicate would carry its own slack and so
/// count twice in the objective.
pub fn soft_margin_qp(constraints: &[Vec<f64>], dim: usize) -> Result<SoftMargin, SolverFailure> {
    if constraints.is_empty() {
        return Ok(SoftMargin { w: vec![0.0; dim], slack: 0.0, objective: 0.0 });
    }
    match both_methods(constraints, dim) {
        (Ok(p), Ok(d)) => {
            let (up, ud) = (unit(&p.w), unit(&d.w));
            let apart = up.iter().zip(&ud).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let gap = (p.objective - d.objective).abs() / p.objective.abs().max(1.0);
            if apart <= AGREEMENT && gap <= AGREEMENT {
                Ok(p)
            } else {
                Err(SolverFailure(format!("the primal and the dual answers disagree (directions {apart:.2e} apart, objectives {} and {})", p.objective, d.objective)))
            }
        }
        (p, d) => Err(SolverFailure([p.err(), d.err()].into_iter().flatten().flatten().collect::<Vec<_>>().join("; "))),
    }
}

/// The certified answer of the primal methods and of the dual methods, each the first of its
/// attempts that passes [`certify`], or what went wrong with every attempt.
pub(crate) fn both_methods(constraints: &[Vec<f64>], dim: usize) -> (Result<SoftMargin, Vec<String>>, Result<SoftMargin, Vec<String>>) {
    let accept = |failures: &mut Vec<String>, name: String, answer: Result<Vec<f64>, String>| match answer
        .and_then(|approx| certify(constraints, &approx).ok_or_else(|| "its answer fails the program's optimality conditions".to_string()))
    {
        Ok(c) => Some(c),
        Err(e) => {
            failures.push(format!("{name}: {e}"));
            None
        }
    };
    let mut primal_failures = Vec::new();
    let primal = [(1.0, true), (1.0 / SLACK_PENALTY, true), (1.0, false)].into_iter().find_map(|(scale, equilibrate)| {
        let answer = soft_margin_clarabel(constraints, dim, scale, equilibrate);
        accept(&mut primal_failures, format!("clarabel (objective x {scale}, equilibration {equilibrate})"), answer)
    });
    let mut dual_failures = Vec::new();
    let dual = accept(&mut dual_failures, "clarabel on the dual".into(), soft_margin_dual_clarabel(constraints, dim))
        .or_else(|| accept(&mut dual_failures, "coordinate descent on the dual".into(), dual_coordinate_descent(constraints, dim)));
    (primal.ok_or(primal_failures), dual.ok_or(dual_failures))
}

fn unit(w: &[f64]) -> Vec<f64> {
    let n = norm(w);
    if n > 1e-9 { w.iter().map(|x| x / n).collect() } else { vec![0.0; w.len()] }
}

/// Variables `(w, xi)`; the objective times `scale` (same minimiser, other conditioning).
fn soft_margin_clarabel(constraints: &[Vec<f64>], dim: usize, scale: f64, equilibrate: bool) -> Result<Vec<f64>, String> {
    let m = constraints.len();
    let n = dim + m;
    // Clarabel minimises x'Px/2 + q'x: P = 2 I on w, 0 on xi.
    let p = {
        let colptr: Vec<usize> = (0..=n).map(|j| j.min(dim)).collect();
        CscMatrix::new(n, n, colptr, (0..dim).collect(), vec![2.0 * scale; dim])
    };
    let mut q = vec![0.0; dim];
    q.extend(std::iter::repeat_n(SLACK_PENALTY * scale, m));
    // A x + s = b, s >= 0: -d.w - xi <= -1, then -xi <= 0.
    let mut rows = Vec::with_capacity(2 * m);
    for (i, d) in constraints.iter().enumerate() {
        let mut r: Vec<f64> = d.iter().map(|x| -x).collect();
        r.resize(n, 0.0);
        r[dim + i] = -1.0;
        rows.push(r);
    }
    for i in 0..m {
        let mut r = vec![0.0; n];
        r[dim + i] = -1.0;
        rows.push(r);
    }
    let mut b = vec![-1.0; m];
    b.extend(std::iter::repeat_n(0.0, m));
    let x = clarabel_solve(&p, &q, &csc(&rows, n), &b, equilibrate)?;
    Ok(x[..dim].to_vec())
}

/// The dual `min l'Gl - 2 sum l`, `0 <= l <= SLACK_PENALTY / 2`, `G_ij = d_i . d_j`, as
/// its own clarabel problem (other variables, other conditioning); `w = sum l_i d_i`.
fn soft_margin_dual_clarabel(constraints: &[Vec<f64>], dim: usize) -> Result<Vec<f64>, String> {
    let m = constraints.len();
    // Clarabel takes the upper triangle of P.
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..m {
        for i in 0..=j {
            let g = crate::game::dot(&constraints[i], &constraints[j]);
            if g != 0.0 {
                rowval.push(i);
                nzval.push(2.0 * g);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(m, m, colptr, rowval, nzval);
    let q = vec![-2.0; m];
    let mut rows = Vec::with_capacity(2 * m);
    for sign in [-1.0, 1.0] {
        for i in 0..m {
            let mut r = vec![0.0; m];
            r[i] = sign;
            rows.push(r);
        }
    }
    let mut b = vec![0.0; m];
    b.extend(std::iter::repeat_n(SLACK_PENALTY / 2.0, m));
    let lambda = clarabel_solve(&p, &q, &csc(&rows, m), &b, true)?;
    let mut w = vec![0.0; dim];
    for (l, d) in lambda.iter().zip(constraints) {
        for (wk, dk) in w.iter_mut().zip(d) {
            *wk += l * dk;
        }
    }
    Ok(w)
}

/// Exact coordinate descent on the dual `min l'Gl - 2 sum l`, `0 <= l <= SLACK_PENALTY / 2`
/// (the unit constraints make `G_ii = 1`): each step minimises over one multiplier exactly,
/// keeping `w = sum l_i d_i` current. A method of its own, sharing no code with clarabel.
fn dual_coordinate_descent(constraints: &[Vec<f64>], dim: usize) -> Result<Vec<f64>, String> {
    use crate::game::dot;
    let cap = SLACK_PENALTY / 2.0;
    let mut lambda = vec![0.0; constraints.len()];
    let mut w = vec![0.0; dim];
    let sq: Vec<f64> = constraints.iter().map(|d| dot(d, d)).collect();
    // The answer only has to show the active set: `certify` then solves it exactly.
    let mut largest = 0.0;
    for _ in 0..100_000 {
        let mut worst: f64 = 0.0;
        for (i, d) in constraints.iter().enumerate() {
            if sq[i] < 1e-18 {
                continue;
            }
            let gradient = dot(d, &w) - 1.0;
            // The projected gradient: how far this multiplier is from its own optimum.
            let pg = if lambda[i] <= 0.0 {
                gradient.min(0.0)
            } else if lambda[i] >= cap {
                gradient.max(0.0)
            } else {
                gradient
            };
            worst = worst.max(pg.abs());
            if pg != 0.0 {
                let next = (lambda[i] - gradient / sq[i]).clamp(0.0, cap);
                let step = next - lambda[i];
                lambda[i] = next;
                for (wk, dk) in w.iter_mut().zip(d) {
                    *wk += step * dk;
                }
            }
        }
        // Recomputed each sweep so that rounding in the running updates does not pile up.
        w = vec![0.0; dim];
        for (l, d) in lambda.iter().zip(constraints) {
            for (wk, dk) in w.iter_mut().zip(d) {
                *wk += l * dk;
            }
        }
        if worst < 1e-10 * w.iter().fold(1.0f64, |m, x| m.max(x.abs())) {
            return Ok(w);
        }
        largest = worst;
    }
    // Degenerate problems (more active constraints than dimensions) can make it crawl.
    Err(format!("not converged in 100000 sweeps (largest projected gradient {largest:.1e})"))
}

/// The program's exact optimum, when `approx` lies close enough to it to show its active
/// set; `None` otherwise. Constraints with `d.w = 1` (set A) carry free multipliers, those
/// with slack (set B) the bound `SLACK_PENALTY / 2`, the others none: `w = sum_A l_a d_a +
/// (C/2) sum_B d_b` with `d_a . w = 1` on A. The answer is returned only when it meets
/// every optimality condition (KKT) of the program, which for a convex program with a
/// unique `w` makes it the minimiser whatever method gave `approx`: each constraint on its
/// side of the margin, and multipliers within `[0, C/2]` that give back `w` (found by LP
/// when the active constraints are linearly dependent and the solve's own are outside).
/// Several widths of "on the margin" are tried, since a solver's answer is only close.
fn certify(constraints: &[Vec<f64>], approx: &[f64]) -> Option<SoftMargin> {
    [1e-5, 1e-7, 1e-3].into_iter().find_map(|width| certify_on(constraints, approx, width))
}

fn certify_on(constraints: &[Vec<f64>], approx: &[f64], width: f64) -> Option<SoftMargin> {
    use crate::game::dot;
    let cap = SLACK_PENALTY / 2.0;
    let dim = approx.len();
    let margin: Vec<f64> = constraints.iter().map(|d| dot(d, approx)).collect();
    let on: Vec<bool> = margin.iter().map(|m| (m - 1.0).abs() <= width).collect();
    let inside: Vec<bool> = margin.iter().map(|m| *m < 1.0 - width).collect();
    let active: Vec<&Vec<f64>> = constraints.iter().zip(&on).filter(|(_, a)| **a).map(|(d, _)| d).collect();
    let mut base = vec![0.0; dim];
    for (d, _) in constraints.iter().zip(&inside).filter(|(_, b)| **b) {
        for k in 0..dim {
            base[k] += cap * d[k];
        }
    }
    let n = active.len();
    let lambda = if n == 0 {
        Vec::new()
    } else {
        let mut gram = vec![vec![0.0; n + 1]; n];
        for i in 0..n {
            for j in 0..n {
                gram[i][j] = dot(active[i], active[j]);
            }
            gram[i][n] = 1.0 - dot(active[i], &base);
        }
        solve_consistent(gram)?
    };
    let mut w = base.clone();
    for (l, d) in lambda.iter().zip(&active) {
        for k in 0..dim {
            w[k] += l * d[k];
        }
    }
    if w.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let tol = 1e-9 * w.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    // Primal side: on the margin, beyond it, or inside it, as classified.
    let sides_ok = constraints.iter().enumerate().all(|(i, d)| {
        let m = dot(d, &w);
        if on[i] {
            (m - 1.0).abs() <= tol
        } else if inside[i] {
            m <= 1.0 + tol
        } else {
            m >= 1.0 - tol
        }
    });
    if !sides_ok {
        return None;
    }
    // Dual side: multipliers in the box that give back w.
    let in_box = |l: &[f64]| l.iter().all(|&x| (-1e-9 * cap..=cap * (1.0 + 1e-9)).contains(&x));
    let multipliers = if in_box(&lambda) {
        lambda
    } else {
        let residual: Vec<f64> = w.iter().zip(&base).map(|(a, b)| a - b).collect();
        multipliers_in_box(&active, &residual, cap, tol)?
    };
    let slack: f64 = constraints.iter().map(|d| (1.0 - dot(d, &w)).max(0.0)).sum();
    let objective = dot(&w, &w) + SLACK_PENALTY * slack;
    // Strong duality as a last check: the dual's value at these multipliers is the same.
    let total: f64 = multipliers.iter().sum::<f64>() + cap * inside.iter().filter(|b| **b).count() as f64;
    let dual_value = 2.0 * total - dot(&w, &w);
    if (objective - dual_value).abs() > 1e-7 * objective.abs().max(1.0) {
        return None;
    }
    // Below the certificate's tolerance a slack is arithmetic noise, not a contradiction.
    Some(SoftMargin { objective, slack: if slack < 1e-7 { 0.0 } else { slack }, w })
}

/// Multipliers `l` with `0 <= l <= cap` and `sum l_a d_a = target`, by LP (the least total
/// deviation), when the active constraints are dependent and the elimination chose others.
fn multipliers_in_box(active: &[&Vec<f64>], target: &[f64], cap: f64, tol: f64) -> Option<Vec<f64>> {
    let mut vars = variables!();
    let l: Vec<Variable> = active.iter().map(|_| vars.add(variable().min(0.0).max(cap))).collect();
    let over: Vec<Variable> = target.iter().map(|_| vars.add(variable().min(0.0))).collect();
    let under: Vec<Variable> = target.iter().map(|_| vars.add(variable().min(0.0))).collect();
    let deviation: Expression = over.iter().chain(&under).map(|v| Expression::from(*v)).sum();
    let mut model = vars.minimise(deviation.clone()).using(microlp);
    for k in 0..target.len() {
        let column: Vec<f64> = active.iter().map(|d| d[k]).collect();
        model = model.with(constraint!(linear(&column, &l) + over[k] - under[k] == target[k]));
    }
    let sol = model.solve().ok()?;
    (sol.eval(&deviation) <= tol).then(|| l.iter().map(|v| sol.value(*v)).collect())
}

/// Gaussian elimination with partial pivoting on an augmented matrix; dependent rows (a
/// duplicated or combined constraint) get a zero multiplier when they are consistent.
#[allow(clippy::needless_range_loop, reason = "matrix code: rows and columns are indexed together")]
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
    use rand::{Rng, SeedableRng};

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn min_norm_point_of_two_halfspaces() {
        // d1 = (1, 0), d2 = (0, 1): the minimum-norm point with d.w >= 1 is (1, 1), no slack.
        let s = soft_margin_qp(&[vec![1.0, 0.0], vec![0.0, 1.0]], 2).unwrap();
        assert!(close(&s.w, &[1.0, 1.0], 1e-12), "{s:?}");
        assert_eq!(s.slack, 0.0);
    }

    #[test]
    fn a_constraint_with_room_to_spare_does_not_move_the_optimum() {
        // 0.5 w0 >= 1 forces w0 >= 2; then (1,1)/sqrt2 . (2, 0) = 1.41 >= 1 has room to spare.
        let s = 0.5f64.sqrt();
        let m = soft_margin_qp(&[vec![s, s], vec![0.5, 0.0]], 2).unwrap();
        assert!(close(&m.w, &[2.0, 0.0], 1e-12), "{m:?}");
    }

    #[test]
    fn contradicting_constraints_cancel_with_slack_instead_of_failing() {
        // d and -d: no w meets both; the soft margin pays 1 + 1 of slack at w = 0.
        let m = soft_margin_qp(&[vec![1.0, 0.0], vec![-1.0, 0.0]], 2).unwrap();
        assert!(m.w.iter().all(|x| x.abs() < 1e-12), "{m:?}");
        assert!((m.slack - 2.0).abs() < 1e-9, "{m:?}");
        // A tie beside a strict constraint: the strict direction survives, the tie is 0.
        let m = soft_margin_qp(&[vec![1.0, 0.0], vec![-1.0, 0.0], vec![0.0, 1.0]], 2).unwrap();
        assert!(close(&m.w, &[0.0, 1.0], 1e-12), "{m:?}");
        assert!((m.slack - 2.0).abs() < 1e-9);
    }

    #[test]
    fn both_methods_agree_on_random_problems_with_ties() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..60 {
            let dim = rng.random_range(2..=9);
            let m = rng.random_range(1..=25);
            let mut cons: Vec<Vec<f64>> = (0..m)
                .map(|_| {
                    let v: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let n = norm(&v);
                    v.iter().map(|x| x / n).collect()
                })
                .collect();
            // Ties on purpose: the negation of some constraints.
            if case % 2 == 0 {
                let neg: Vec<f64> = cons[0].iter().map(|x| -x).collect();
                cons.push(neg);
            }
            let a = soft_margin_qp(&cons, dim).unwrap();
            let b = certify(&cons, &soft_margin_dual_clarabel(&cons, dim).unwrap()).unwrap_or_else(|| panic!("case {case}"));
            assert!(close(&a.w, &b.w, 1e-6), "case {case}: {a:?} vs {b:?}");
            assert!((a.slack - b.slack).abs() < 1e-5, "case {case}: {a:?} vs {b:?}");
            // The objective is no worse than at w = 0 (slack m there).
            let objective = |s: &SoftMargin| crate::game::dot(&s.w, &s.w) + SLACK_PENALTY * s.slack;
            assert!(objective(&a) <= SLACK_PENALTY * cons.len() as f64 + 1e-9);
        }
    }

    #[test]
    fn redundant_constraint_detected_by_both_lp_methods() {
        // With w1 >= 0 and w2 >= 0, w1 + w2 >= 0 follows: its minimum is 0.
        let a = [1.0, 0.0];
        let b = [0.0, 1.0];
        let c = [1.0, 1.0];
        assert!(min_over_cone(&c, &[&a, &b]).unwrap() >= -1e-7);
        assert!(min_over_cone(&a, &[&c]).unwrap() < -0.5);
        assert!(min_over_cone_clarabel(&c, &[&a, &b]).unwrap() >= -1e-7);
        assert!((min_over_cone_clarabel(&a, &[&c]).unwrap() - min_over_cone_microlp(&a, &[&c]).unwrap()).abs() < 1e-7);
    }

    #[test]
    fn a_problem_no_method_solves_is_an_error_naming_each_attempt() {
        let e = soft_margin_qp(&[vec![f64::NAN, 1.0], vec![0.0, 1.0]], 2).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("objective x 1") && text.contains("objective x 0.001") && text.contains("the dual"), "{text}");
    }
}
