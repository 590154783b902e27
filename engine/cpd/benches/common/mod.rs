//! The scene the CPD benchmarks share: two 500-cell aggregates (seeds 1 and 2) one CP diameter
//! apart, 10,000 CPs, after 3,000 start-up steps of dt = 1e-4 (seed 7).

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::{fusion_pair, spherical_aggregate};
use cpd::system::ParticleState;

pub fn never() -> bool {
    false
}

pub fn relaxed_pair() -> ParticleState {
    let pair = fusion_pair(
        &spherical_aggregate(500, 1),
        &spherical_aggregate(500, 2),
        1.0,
    );
    let mut warm = Simulation::new(
        pair,
        ModelParameters::default(),
        IntegratorSettings::default(),
        7,
        0,
    );
    warm.run(3000, &never, 1000).expect("start-up");
    warm.into_state()
}
