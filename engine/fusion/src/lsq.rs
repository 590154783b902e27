//! Nonlinear least squares through the `levenberg-marquardt` crate, with a central-difference
//! Jacobian and the parameter covariance (JᵀJ)⁻¹ at the optimum.

use crate::error::{FusionError, Result};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// The outcome of a least-squares fit.
#[derive(Debug, Clone)]
pub struct LeastSquares {
    pub params: DVector<f64>,
    /// (JᵀJ)⁻¹ at the optimum (multiply by the residual variance when the data had no errors).
    pub inverse_normal: DMatrix<f64>,
    /// Σ residual².
    pub sum_of_squares: f64,
    pub points: usize,
    pub evaluations: usize,
}

impl LeastSquares {
    pub fn degrees_of_freedom(&self) -> usize {
        self.points.saturating_sub(self.params.len())
    }

    /// Standard errors: with `scale_by_residuals` the covariance is s²(JᵀJ)⁻¹, s² = SSR/(n − p)
    /// (unknown data errors); otherwise (JᵀJ)⁻¹ (residuals already divided by known errors).
    pub fn standard_errors(&self, scale_by_residuals: bool) -> Vec<f64> {
        let dof = self.degrees_of_freedom().max(1) as f64;
        let s2 = if scale_by_residuals {
            self.sum_of_squares / dof
        } else {
            1.0
        };
        (0..self.params.len())
            .map(|i| (s2 * self.inverse_normal[(i, i)]).max(0.0).sqrt())
            .collect()
    }
}

struct Problem<'a, F> {
    residual: &'a F,
    params: DVector<f64>,
    current: Option<DVector<f64>>,
    steps: Vec<f64>,
    evaluations: usize,
}

impl<F> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, F>
where
    F: Fn(&DVector<f64>) -> Result<DVector<f64>>,
{
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.params.copy_from(x);
        self.evaluations += 1;
        self.current = (self.residual)(x)
            .ok()
            .filter(|r| r.iter().all(|v| v.is_finite()));
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.current.clone()
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        jacobian(self.residual, &self.params, &self.steps)
    }
}

fn jacobian<F>(residual: &F, params: &DVector<f64>, steps: &[f64]) -> Option<DMatrix<f64>>
where
    F: Fn(&DVector<f64>) -> Result<DVector<f64>>,
{
    let mut columns = Vec::with_capacity(params.len());
    for (i, &step) in steps.iter().enumerate() {
        let mut plus = params.clone();
        let mut minus = params.clone();
        plus[i] += step;
        minus[i] -= step;
        let (rp, rm) = (residual(&plus).ok()?, residual(&minus).ok()?);
        columns.push((rp - rm) / (2.0 * step));
    }
    let j = DMatrix::from_columns(&columns);
    j.iter().all(|v| v.is_finite()).then_some(j)
}

/// Minimises |r(p)|² from `initial`; `steps` are the finite-difference steps per parameter.
pub fn minimize<F>(residual: F, initial: &[f64], steps: &[f64]) -> Result<LeastSquares>
where
    F: Fn(&DVector<f64>) -> Result<DVector<f64>>,
{
    let initial = DVector::from_column_slice(initial);
    let first = residual(&initial)?;
    let points = first.len();
    if points < initial.len() {
        return Err(FusionError::Series(format!(
            "{points} data points cannot fix {} parameters",
            initial.len()
        )));
    }
    let mut problem = Problem {
        residual: &residual,
        params: initial.clone(),
        current: None,
        steps: steps.to_vec(),
        evaluations: 0,
    };
    problem.set_params(&initial);
    let (problem, report) = LevenbergMarquardt::new()
        .with_ftol(1e-12)
        .with_xtol(1e-12)
        .with_gtol(1e-12)
        .with_patience(200)
        .minimize(problem);
    if report.termination.was_usage_issue() || problem.current.is_none() {
        return Err(FusionError::Numerical(format!(
            "least squares did not converge: {:?}",
            report.termination
        )));
    }
    let params = problem.params.clone();
    let r = residual(&params)?;
    let j = jacobian(&residual, &params, steps)
        .ok_or_else(|| FusionError::Numerical("Jacobian not finite at the optimum".into()))?;
    let normal = j.transpose() * &j;
    let inverse_normal = normal.clone().try_inverse().ok_or_else(|| {
        FusionError::Numerical(
            "singular normal matrix: parameters not determined by the data".into(),
        )
    })?;
    Ok(LeastSquares {
        params,
        inverse_normal,
        sum_of_squares: r.norm_squared(),
        points,
        evaluations: problem.evaluations + report.number_of_evaluations,
    })
}
