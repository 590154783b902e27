//! Dormand–Prince 5(4) with Hairer's continuous extension (the `dopri5` dense output), for the one
//! fusion law that does not separate (contracting cylinders). Fixed-size state, no allocation per
//! step; the accepted steps and their dense coefficients are kept for interpolation.

use crate::error::{FusionError, Result};

pub const DIM: usize = 2;
pub type State = [f64; DIM];

// Butcher tableau (Dormand & Prince 1980).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// One accepted step [x0, x0 + h] with the coefficients of its quartic continuous extension.
#[derive(Debug, Clone, Copy)]
pub struct DenseStep {
    pub x0: f64,
    pub h: f64,
    coefficients: [State; 5],
}

impl DenseStep {
    /// y(x0 + σh), σ ∈ [0, 1].
    pub fn eval(&self, sigma: f64) -> State {
        let [r1, r2, r3, r4, r5] = &self.coefficients;
        let s1 = 1.0 - sigma;
        std::array::from_fn(|i| {
            r1[i] + sigma * (r2[i] + s1 * (r3[i] + sigma * (r4[i] + s1 * r5[i])))
        })
    }

    /// y(x0 + σh) and dy/dσ.
    pub fn eval_with_slope(&self, sigma: f64) -> (State, State) {
        let [r1, r2, r3, r4, r5] = &self.coefficients;
        let s1 = 1.0 - sigma;
        let mut y = [0.0; DIM];
        let mut dy = [0.0; DIM];
        for i in 0..DIM {
            let a = r4[i] + s1 * r5[i];
            let b = r3[i] + sigma * a;
            let db = a - sigma * r5[i];
            let c = r2[i] + s1 * b;
            let dc = -b + s1 * db;
            y[i] = r1[i] + sigma * c;
            dy[i] = c + sigma * dc;
        }
        (y, dy)
    }

    pub fn start(&self) -> State {
        self.coefficients[0]
    }

    pub fn end(&self) -> State {
        std::array::from_fn(|i| self.coefficients[0][i] + self.coefficients[1][i])
    }
}

/// Error control of an integration: tolerances, the first step and a step budget.
#[derive(Debug, Clone, Copy)]
pub struct Tolerance {
    pub relative: f64,
    pub absolute: f64,
    pub first_step: f64,
    pub max_steps: usize,
}

/// Integrates y' = f(x, y) from (x0, y0) until `stop(y)` holds, returning the accepted steps.
/// `f` may fail (domain errors propagate). At most `max_steps` steps.
pub fn integrate<F, S>(
    mut f: F,
    x0: f64,
    y0: State,
    tol: Tolerance,
    mut stop: S,
    steps: &mut Vec<DenseStep>,
) -> Result<()>
where
    F: FnMut(f64, &State) -> Result<State>,
    S: FnMut(&State) -> bool,
{
    steps.clear();
    let (mut x, mut y) = (x0, y0);
    let mut h = tol.first_step;
    let max_steps = tol.max_steps;
    let mut k1 = f(x, &y)?;
    let mut rejected_in_a_row = 0;
    let comb = |y: &State, terms: &[(f64, &State)], h: f64| -> State {
        std::array::from_fn(|i| y[i] + h * terms.iter().map(|(a, k)| a * k[i]).sum::<f64>())
    };
    while steps.len() < max_steps {
        let k2 = f(x + C2 * h, &comb(&y, &[(A21, &k1)], h))?;
        let k3 = f(x + C3 * h, &comb(&y, &[(A31, &k1), (A32, &k2)], h))?;
        let k4 = f(
            x + C4 * h,
            &comb(&y, &[(A41, &k1), (A42, &k2), (A43, &k3)], h),
        )?;
        let k5 = f(
            x + C5 * h,
            &comb(&y, &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)], h),
        )?;
        let k6 = f(
            x + h,
            &comb(
                &y,
                &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
                h,
            ),
        )?;
        let y1 = comb(
            &y,
            &[(A71, &k1), (A73, &k3), (A74, &k4), (A75, &k5), (A76, &k6)],
            h,
        );
        let k7 = f(x + h, &y1)?;
        let mut err = 0.0;
        for i in 0..DIM {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let scale = tol.absolute + tol.relative * y[i].abs().max(y1[i].abs());
            err += (e / scale).powi(2);
        }
        let err = (err / DIM as f64).sqrt();
        if !err.is_finite() {
            return Err(FusionError::Numerical(format!(
                "non-finite error estimate at x = {x}"
            )));
        }
        let factor = if err == 0.0 {
            5.0
        } else {
            (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
        };
        if err <= 1.0 {
            let ydiff: State = std::array::from_fn(|i| y1[i] - y[i]);
            let bspl: State = std::array::from_fn(|i| h * k1[i] - ydiff[i]);
            let r4: State = std::array::from_fn(|i| ydiff[i] - h * k7[i] - bspl[i]);
            let r5: State = std::array::from_fn(|i| {
                h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i])
            });
            steps.push(DenseStep {
                x0: x,
                h,
                coefficients: [y, ydiff, bspl, r4, r5],
            });
            x += h;
            y = y1;
            k1 = k7;
            rejected_in_a_row = 0;
            if stop(&y) {
                return Ok(());
            }
            h *= factor;
        } else {
            rejected_in_a_row += 1;
            if rejected_in_a_row > 60 {
                return Err(FusionError::Numerical(format!(
                    "step size underflow at x = {x}"
                )));
            }
            h *= factor.min(1.0);
        }
    }
    Err(FusionError::Numerical(format!(
        "more than {max_steps} steps"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rotation y'' = −y: exact cos/sin; checks the tableau, the error control and the dense output.
    #[test]
    fn harmonic_oscillator_dense_output() {
        let mut steps = Vec::new();
        let tol = Tolerance {
            relative: 1e-11,
            absolute: 1e-11,
            first_step: 0.01,
            max_steps: 100_000,
        };
        integrate(
            |_, y| Ok([y[1], -y[0]]),
            0.0,
            [1.0, 0.0],
            tol,
            |y| y[1] > 0.99,
            &mut steps,
        )
        .unwrap();
        let mut worst: f64 = 0.0;
        for s in &steps {
            for k in 0..=10 {
                let sigma = k as f64 / 10.0;
                let x = s.x0 + sigma * s.h;
                let y = s.eval(sigma);
                worst = worst
                    .max((y[0] - x.cos()).abs())
                    .max((y[1] + x.sin()).abs());
            }
        }
        assert!(worst < 1e-9, "dense output error {worst}");
        let s = &steps[3];
        let d = 1e-6;
        let fd = (s.eval(0.4 + d)[0] - s.eval(0.4 - d)[0]) / (2.0 * d);
        assert!((s.eval_with_slope(0.4).1[0] - fd).abs() < 1e-8);
        assert_eq!(s.eval_with_slope(0.4).0, s.eval(0.4));
        let capped = integrate(
            |_, y| Ok([y[1], -y[0]]),
            0.0,
            [1.0, 0.0],
            Tolerance {
                max_steps: 50,
                ..tol
            },
            |_| false,
            &mut steps,
        );
        assert!(capped.is_err());
    }
}
