//! The fingerprint of a short run, in both precisions, for [`cpd::TRAJECTORY_BITS_VERSION`]:
//! when a change alters any bit of a trajectory this test fails, and the change must bump the
//! version (so that cached aggregates of the old bits are not served) and record the new
//! fingerprints here.

use cpd::forces::Precision;
use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::{fusion_pair, spherical_aggregate};

/// FNV-1a over the bits of every coordinate.
fn fingerprint(x: &[f64], y: &[f64], z: &[f64]) -> u64 {
    x.iter()
        .chain(y)
        .chain(z)
        .flat_map(|v| v.to_bits().to_le_bytes())
        .fold(0xcbf29ce484222325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x100000001b3)
        })
}

fn run(precision: Precision) -> u64 {
    let pair = fusion_pair(
        &spherical_aggregate(30, 11),
        &spherical_aggregate(20, 12),
        1.0,
    );
    let settings = IntegratorSettings {
        precision,
        ..IntegratorSettings::default()
    };
    let mut sim = Simulation::new(pair, ModelParameters::default(), settings, 9, 0);
    sim.run(600, &|| false, 1).unwrap();
    let state = sim.into_state();
    fingerprint(&state.x, &state.y, &state.z)
}

#[test]
fn trajectory_bits_match_the_version() {
    let got = [run(Precision::Double), run(Precision::Single)];
    println!("version {}: {got:#018x?}", cpd::TRAJECTORY_BITS_VERSION);
    assert_eq!(cpd::TRAJECTORY_BITS_VERSION, 2);
    assert_eq!(
        got, FINGERPRINTS_V2,
        "the trajectory bits changed: bump cpd::TRAJECTORY_BITS_VERSION and record the new \
         fingerprints here"
    );
}

const FINGERPRINTS_V2: [u64; 2] = [0xcd15027ed3c42408, 0xf95a69f46d5977f9];
