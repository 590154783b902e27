//! Scene builders: spherical aggregates, cylinders periodic along their axis, and pairs of them
//! one CP diameter apart, ready for fusion.
//!
//! Cells are placed on a simple cubic lattice of spacing a = v_cell^{1/3}, with v_cell = 8.89
//! σ³ — the volume per cell of the thesis's 500-cell aggregate of radius 10.2 — keeping the sites
//! nearest the centre (sphere) or the axis (cylinder). Each cell's ten CPs sit on a fixed template
//! (two staggered pentagons, nearest distances ≈ 1 σ) turned by a random rotation per cell.
//! The start is not an equilibrium: `equilibrate` relaxes it (the integrator's start-up cap takes
//! the overlaps), after which the aggregate finds the density of the model itself.

use crate::integrator::{IntegratorSettings, RunError, Simulation};
use crate::params::{ModelParameters, PARTICLES_PER_CELL};
use crate::system::{ParticleState, SimulationBox};
use rand_core::TryRng;

/// Volume per cell of the thesis's aggregates (4/3 π 10.2³ / 500).
pub const CELL_VOLUME: f64 = 8.89;

/// The ten CP offsets of a cell: two pentagons of radius 0.95 at z = ±0.4, staggered by 36°.
fn cell_template() -> [[f64; 3]; PARTICLES_PER_CELL] {
    std::array::from_fn(|k| {
        let layer = (k / 5) as f64;
        let phi = (2.0 * std::f64::consts::PI / 5.0) * (k % 5) as f64
            + layer * std::f64::consts::PI / 5.0;
        [
            0.95 * phi.cos(),
            0.95 * phi.sin(),
            if k < 5 { 0.4 } else { -0.4 },
        ]
    })
}

/// A uniformly random rotation matrix from a counter-based stream (unit quaternion).
fn random_rotation(seed: u64, cell: u64) -> [[f64; 3]; 3] {
    let mut stream = counter_noise::NoiseStream::new(seed, cell, u64::MAX);
    let q: [f64; 4] = loop {
        let v: [f64; 4] = std::array::from_fn(|_| {
            let u = stream.try_next_u64().unwrap_or_default();
            2.0 * (u >> 11) as f64 / (1u64 << 53) as f64 - 1.0
        });
        let n2: f64 = v.iter().map(|a| a * a).sum();
        if n2 > 1e-6 && n2 <= 1.0 {
            let n = n2.sqrt();
            break v.map(|a| a / n);
        }
    };
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn cells_at(
    centres: &[[f64; 3]],
    seed: u64,
    aggregate: u8,
    bounds: SimulationBox,
) -> ParticleState {
    let template = cell_template();
    let mut positions = Vec::with_capacity(centres.len() * PARTICLES_PER_CELL);
    for (c, centre) in centres.iter().enumerate() {
        let rot = random_rotation(seed, c as u64);
        for t in &template {
            positions.push(std::array::from_fn(|a| {
                let v = centre[a] + rot[a][0] * t[0] + rot[a][1] * t[1] + rot[a][2] * t[2];
                bounds.fold(a, v)
            }));
        }
    }
    ParticleState::new(&positions, vec![aggregate; centres.len()], bounds)
}

fn lattice_spacing() -> f64 {
    CELL_VOLUME.cbrt()
}

/// An unequilibrated spherical aggregate of `cells` cells centred at the origin.
pub fn spherical_aggregate(cells: usize, seed: u64) -> ParticleState {
    let a = lattice_spacing();
    let reach = ((cells as f64 * CELL_VOLUME * 3.0 / (4.0 * std::f64::consts::PI)).cbrt() / a)
        .ceil() as i64
        + 2;
    let mut sites: Vec<[f64; 3]> = Vec::new();
    for i in -reach..=reach {
        for j in -reach..=reach {
            for k in -reach..=reach {
                sites.push([i as f64 * a, j as f64 * a, k as f64 * a]);
            }
        }
    }
    // Nearest the centre first; ties broken by the coordinates, so the choice is deterministic.
    sites.sort_by(|p, q| {
        let (rp, rq) = (
            p.iter().map(|v| v * v).sum::<f64>(),
            q.iter().map(|v| v * v).sum::<f64>(),
        );
        rp.total_cmp(&rq)
            .then(p[0].total_cmp(&q[0]))
            .then(p[1].total_cmp(&q[1]))
            .then(p[2].total_cmp(&q[2]))
    });
    sites.truncate(cells);
    cells_at(&sites, seed, 0, SimulationBox::OPEN)
}

/// Lattice sites of a cylinder along z, periodic with `length` rounded to whole lattice layers,
/// out to `reach` from the axis, nearest the axis first (ties broken by the coordinates, so the
/// choice is deterministic); and the box.
fn cylinder_sites(reach: f64, length: f64) -> (Vec<[f64; 3]>, SimulationBox) {
    let a = lattice_spacing();
    let layers = (length / a).round().max(1.0) as usize;
    let steps = (reach / a).ceil() as i64 + 1;
    let mut sites = Vec::new();
    for k in 0..layers {
        for i in -steps..=steps {
            for j in -steps..=steps {
                let (x, y) = (i as f64 * a, j as f64 * a);
                if x * x + y * y <= reach * reach {
                    sites.push([x, y, (k as f64 + 0.5) * a]);
                }
            }
        }
    }
    sites.sort_by(|p, q| {
        (p[0] * p[0] + p[1] * p[1])
            .total_cmp(&(q[0] * q[0] + q[1] * q[1]))
            .then(p[2].total_cmp(&q[2]))
            .then(p[0].total_cmp(&q[0]))
            .then(p[1].total_cmp(&q[1]))
    });
    let bounds = SimulationBox {
        lengths: [0.0, 0.0, layers as f64 * a],
        periodic: [false, false, true],
    };
    (sites, bounds)
}

/// An unequilibrated cylinder of radius `radius` along z, periodic with length `length` (rounded
/// to whole lattice layers).
pub fn cylindrical_aggregate(radius: f64, length: f64, seed: u64) -> ParticleState {
    let (sites, bounds) = cylinder_sites(radius, length);
    cells_at(&sites, seed, 0, bounds)
}

/// An unequilibrated cylinder of exactly `cells` cells along z (the sites nearest the axis),
/// periodic with length `length` (rounded to whole lattice layers): the thesis's cylinders are
/// given by their cell count (1,535 cells, L ≈ 4 R0).
pub fn cylindrical_aggregate_of_cells(cells: usize, length: f64, seed: u64) -> ParticleState {
    let reach = (cells as f64 * CELL_VOLUME / (std::f64::consts::PI * length.max(1.0))).sqrt();
    let (mut sites, bounds) = cylinder_sites(reach + 2.0 * lattice_spacing(), length);
    sites.truncate(cells);
    cells_at(&sites, seed, 0, bounds)
}

/// Centre of mass (open axes only; periodic axes are left alone).
pub fn centre(state: &ParticleState) -> [f64; 3] {
    let n = state.len().max(1) as f64;
    [
        if state.bounds.periodic[0] {
            0.0
        } else {
            state.x.iter().sum::<f64>() / n
        },
        if state.bounds.periodic[1] {
            0.0
        } else {
            state.y.iter().sum::<f64>() / n
        },
        if state.bounds.periodic[2] {
            0.0
        } else {
            state.z.iter().sum::<f64>() / n
        },
    ]
}

/// Two aggregates along x: `first` (aggregate 0) centred at the origin and `second`
/// (aggregate 1) to its right, their closest particle centres `gap` apart along x (one CP
/// diameter in the thesis). Both must share the periodic set-up (open, or periodic along z).
pub fn fusion_pair(first: &ParticleState, second: &ParticleState, gap: f64) -> ParticleState {
    let (c1, c2) = (centre(first), centre(second));
    let mut pair = ParticleState {
        cell_aggregate: vec![0; first.cells()],
        ..first.clone()
    };
    for (v, c) in [
        (&mut pair.x, c1[0]),
        (&mut pair.y, c1[1]),
        (&mut pair.z, c1[2]),
    ] {
        v.iter_mut().for_each(|p| *p -= c);
    }
    let right_edge = pair.x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let left_edge = second.x.iter().copied().fold(f64::INFINITY, f64::min) - c2[0];
    let offset = [right_edge - left_edge + gap - c2[0], -c2[1], -c2[2]];
    let other = ParticleState {
        cell_aggregate: vec![1; second.cells()],
        ..second.clone()
    };
    pair.append(&other, offset);
    pair
}

/// Runs the model's dynamics for `time` (CPD units) from step 0 with the start-up cap.
pub fn equilibrate(
    state: ParticleState,
    params: ModelParameters,
    settings: IntegratorSettings,
    seed: u64,
    time: f64,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<ParticleState, RunError> {
    let mut sim = Simulation::new(state, params, settings, seed, 0);
    let steps = (time / params.time_step).round() as u64;
    sim.run(steps, cancelled, 1)?;
    Ok(sim.into_state())
}

/// The wall of a tube along z built from copies of one aggregate (thesis Fig. 2.16, and the
/// printed tubes of Fig. 2.1): `ring` copies on a circle around the z axis, each turned about z
/// to face the axis, neighbours' closest particle centres about `gap` apart; for an open
/// (spherical) aggregate, `layers` such rings stacked along z, `gap` apart, straight above one
/// another. A cylinder periodic along z gives one ring of parallel cylinders (`layers` must be 1:
/// the periodic length is the tube's). Copy k = layer·ring + position is aggregate k.
pub fn tube(
    aggregate: &ParticleState,
    ring: usize,
    layers: usize,
    gap: f64,
) -> Result<ParticleState, String> {
    let periodic_axis = aggregate.bounds.periodic[2];
    if aggregate.bounds.periodic[0] || aggregate.bounds.periodic[1] {
        return Err("the aggregate may be periodic along z only".into());
    }
    if ring < 3 {
        return Err(format!("a ring needs at least 3 aggregates (got {ring})"));
    }
    if layers == 0 || (periodic_axis && layers != 1) {
        return Err(format!(
            "layers must be >= 1, and 1 for cylinders periodic along z (got {layers})"
        ));
    }
    if ring * layers > usize::from(u8::MAX) + 1 {
        return Err(format!(
            "at most 256 aggregates (got {ring} x {layers} = {})",
            ring * layers
        ));
    }
    let c = centre(aggregate);
    let local: Vec<[f64; 3]> = (0..aggregate.len())
        .map(|i| {
            let p = aggregate.position(i);
            [p[0] - c[0], p[1] - c[1], p[2] - c[2]]
        })
        .collect();
    // Half-widths of the particle centres: across the ring (in the xy plane) and along z.
    let half_width = local.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let half_height = local.iter().map(|p| p[2].abs()).fold(0.0, f64::max);
    // Neighbours on the ring are a chord 2 ρ sin(π/n) apart between centres.
    let ring_radius = (2.0 * half_width + gap) / (2.0 * (std::f64::consts::PI / ring as f64).sin());
    let layer_spacing = 2.0 * half_height + gap;
    let mut state = ParticleState {
        x: Vec::new(),
        y: Vec::new(),
        z: Vec::new(),
        cell_aggregate: Vec::new(),
        bounds: aggregate.bounds,
        // Turned copies would need turned velocities: an inertial run of the wall draws new.
        velocities: None,
    };
    for layer in 0..layers {
        let z0 = (layer as f64 - 0.5 * (layers as f64 - 1.0)) * layer_spacing;
        for k in 0..ring {
            let phi = std::f64::consts::TAU * k as f64 / ring as f64;
            let (s, co) = phi.sin_cos();
            for p in &local {
                state.x.push(ring_radius * co + co * p[0] - s * p[1]);
                state.y.push(ring_radius * s + s * p[0] + co * p[1]);
                state.z.push(
                    aggregate
                        .bounds
                        .fold(2, p[2] + z0 + if periodic_axis { c[2] } else { 0.0 }),
                );
            }
            state.cell_aggregate.extend(std::iter::repeat_n(
                (layer * ring + k) as u8,
                aggregate.cells(),
            ));
        }
    }
    Ok(state)
}
