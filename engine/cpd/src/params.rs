//! The CPD model parameters of Table 2.1 (reduced units of Eq. 2.3), every one overridable.

use serde::{Deserialize, Serialize};

/// Table 2.1 and the integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParameters {
    /// ε_inter, depth of the intercellular LJ (Eq. 2.1a): 40.
    pub epsilon_inter: f64,
    /// σ_inter: 5.
    pub sigma_inter: f64,
    /// δ, the shift of the intercellular LJ (Eq. 2.1c): 4.5.
    pub delta: f64,
    /// r_c, intercellular cutoff: 1.5 (= 1.5 σ_intra).
    pub cutoff_inter: f64,
    /// ε_intra (Eq. 2.1b): 1.48.
    pub epsilon_intra: f64,
    /// σ_intra, the CP diameter and the length unit: 1.
    pub sigma_intra: f64,
    /// k, the confining spring: 10.
    pub spring: f64,
    /// ξ, the cell diameter beyond which the spring acts: 2.
    pub cell_diameter: f64,
    /// D, the CP diffusion coefficient: 1.
    pub diffusion: f64,
    /// μ, the friction coefficient: 1.
    pub friction: f64,
    /// Time step: 1e-4 T.
    pub time_step: f64,
}

impl Default for ModelParameters {
    fn default() -> Self {
        ModelParameters {
            epsilon_inter: 40.0,
            sigma_inter: 5.0,
            delta: 4.5,
            cutoff_inter: 1.5,
            epsilon_intra: 1.48,
            sigma_intra: 1.0,
            spring: 10.0,
            cell_diameter: 2.0,
            diffusion: 1.0,
            friction: 1.0,
            time_step: 1e-4,
        }
    }
}

/// Particles per cell (section 2.2).
pub const PARTICLES_PER_CELL: usize = 10;

impl ModelParameters {
    /// Checks every parameter's range; the error names the parameter.
    pub fn validate(&self) -> Result<(), String> {
        let checks: [(&str, f64, f64, f64); 11] = [
            ("epsilon_inter", self.epsilon_inter, 0.0, 1e4),
            ("sigma_inter", self.sigma_inter, 1e-3, 100.0),
            ("delta", self.delta, 0.0, 100.0),
            ("cutoff_inter", self.cutoff_inter, 0.1, 10.0),
            ("epsilon_intra", self.epsilon_intra, 0.0, 1e4),
            ("sigma_intra", self.sigma_intra, 0.1, 10.0),
            ("spring", self.spring, 0.0, 1e5),
            ("cell_diameter", self.cell_diameter, 0.1, 100.0),
            ("diffusion", self.diffusion, 1e-6, 1e3),
            ("friction", self.friction, 1e-6, 1e3),
            ("time_step", self.time_step, 1e-7, 1e-2),
        ];
        for (name, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!("{name} = {v} is out of range [{lo}, {hi}]"));
            }
        }
        Ok(())
    }
}
