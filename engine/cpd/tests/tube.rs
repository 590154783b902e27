//! The tube scene of Fig. 2.16: layout of the ring, errors, and that a ring of aggregates fuses
//! towards a round tube.

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::{cylindrical_aggregate, equilibrate, spherical_aggregate, tube};
use cpd::tube::tube_profile;

fn never() -> bool {
    false
}

fn relaxed_sphere(cells: usize) -> cpd::system::ParticleState {
    equilibrate(
        spherical_aggregate(cells, 1),
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        1.0,
        &never,
    )
    .unwrap()
}

/// Closest particle centres of aggregates a and b.
fn closest(state: &cpd::system::ParticleState, a: u8, b: u8) -> f64 {
    let labels = state.particle_aggregates();
    let mut best = f64::INFINITY;
    for i in 0..state.len() {
        for j in 0..state.len() {
            if labels[i] == a && labels[j] == b {
                let (p, q) = (state.position(i), state.position(j));
                best = best.min(
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt(),
                );
            }
        }
    }
    best
}

#[test]
fn ring_of_spheres_in_layers() {
    let sphere = relaxed_sphere(20);
    let t = tube(&sphere, 6, 2, 1.0).unwrap();
    assert_eq!(t.cells(), 12 * 20);
    let labels: std::collections::BTreeSet<u8> = t.cell_aggregate.iter().copied().collect();
    assert_eq!(labels, (0..12).collect());
    // Ring neighbours and layer neighbours are about one gap apart, never overlapping.
    for (a, b) in [(0, 1), (5, 0), (0, 6), (7, 8)] {
        let d = closest(&t, a, b);
        assert!((1.0..2.5).contains(&d), "aggregates {a}, {b}: closest {d}");
    }
    let p = tube_profile(&t, 72, 6);
    assert!(p.neck_fill < 0.5, "touching spheres: {p:?}");
    assert!(
        p.outer_roundness < 0.9,
        "a ring of spheres is scalloped: {p:?}"
    );
    assert!(p.inner_radius > 1.0 && p.inner_radius < p.outer_radius);
}

#[test]
fn cylinders_make_one_periodic_ring() {
    let cylinder = cylindrical_aggregate(3.0, 8.0, 1);
    let t = tube(&cylinder, 5, 1, 1.0).unwrap();
    assert_eq!(t.bounds, cylinder.bounds);
    assert_eq!(t.cells(), 5 * cylinder.cells());
    assert!(
        t.z.iter()
            .all(|&z| (0.0..cylinder.bounds.lengths[2]).contains(&z))
    );
    assert!(tube(&cylinder, 5, 2, 1.0).unwrap_err().contains("layers"));
    assert!(
        tube(&cylinder, 2, 1, 1.0)
            .unwrap_err()
            .contains("at least 3")
    );
}

#[test]
fn necks_grow_in_a_ring_of_spheres() {
    let sphere = relaxed_sphere(20);
    let start = tube(&sphere, 6, 1, 1.0).unwrap();
    let before = tube_profile(&start, 72, 6);
    let mut sim = Simulation::new(
        start,
        ModelParameters::default(),
        IntegratorSettings::default(),
        5,
        0,
    );
    sim.run(40_000, &never, 1000).unwrap();
    let after = tube_profile(sim.state(), 72, 6);
    assert!(
        after.neck_fill > 1.5 * before.neck_fill,
        "necks {before:?} -> {after:?}"
    );
}
