//! The surfaces of a slab from its mass profile along z, as the thesis measures the silica
//! surface (Eq. 3.2: "where the silica's mass density has fallen to half its bulk value"):
//! used to place the silica when a supported bilayer is assembled ([`crate::assembly`]) and
//! to measure z′ along a trajectory (the membrane crate's substrate observable).
//!
//! Conventions (the thesis is silent): the slab's bulk value is its mean mass density over the
//! slabs that lie wholly between the 25 % and 75 % points of its cumulative mass along z (the
//! middle half of the slab, away from both surfaces and from where a pore ends); the 50 % point
//! is interpolated linearly between the centres of the last slab at or above half the bulk
//! value and the first below it, walking out of the middle half.

/// The fewest slabs the middle half of a slab must span for a bulk density.
pub const MIN_BULK_SLABS: usize = 2;

/// The 50 % surface of a slab's mass profile (`masses` per slab of width `width_nm` starting
/// at `first_centre_nm`), on the side of `direction` (+1: towards +z): see the module's
/// conventions. None when the middle half spans fewer than [`MIN_BULK_SLABS`] slabs.
pub fn half_density_surface(
    first_centre_nm: f64,
    width_nm: f64,
    masses: &[f64],
    direction: f64,
) -> Option<f64> {
    let total: f64 = masses.iter().sum();
    if total <= 0.0 {
        return None;
    }
    // The slabs that hold the 25 % and the 75 % point of the cumulative mass.
    let (mut quarter, mut three_quarters, mut running) = (None, None, 0.0);
    for (k, m) in masses.iter().enumerate() {
        running += m;
        if quarter.is_none() && running >= 0.25 * total {
            quarter = Some(k);
        }
        if three_quarters.is_none() && running >= 0.75 * total {
            three_quarters = Some(k);
        }
    }
    let (low, high) = (quarter?, three_quarters?);
    // Wholly inside: the slabs strictly between those two.
    if high < low + 1 + MIN_BULK_SLABS {
        return None;
    }
    let inside = &masses[low + 1..high];
    let half = 0.5 * inside.iter().sum::<f64>() / inside.len() as f64;
    let step: isize = if direction > 0.0 { 1 } else { -1 };
    let start = if step > 0 { high - 1 } else { low + 1 } as isize;
    Some(falls_below(
        first_centre_nm,
        width_nm,
        masses,
        start,
        step,
        half,
    ))
}

/// Walking from slab `start` by `step` (±1) while the next slab holds at least `level` (slabs
/// outside the profile hold nothing), where the profile falls below `level`, interpolated
/// linearly between the last slab centre at or above it and the first below.
pub fn falls_below(
    first_centre_nm: f64,
    width_nm: f64,
    masses: &[f64],
    start: isize,
    step: isize,
    level: f64,
) -> f64 {
    let mass = |k: isize| {
        usize::try_from(k)
            .ok()
            .and_then(|k| masses.get(k))
            .copied()
            .unwrap_or(0.0)
    };
    let mut k = start;
    while mass(k + step) >= level {
        k += step;
    }
    let (m_in, m_out) = (mass(k), mass(k + step));
    first_centre_nm + k as f64 * width_nm + step as f64 * width_nm * (m_in - level) / (m_in - m_out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_uniform_slab_has_its_surface_at_its_edge() {
        // Slabs of 0.1 nm centred at 0.05 … 2.95: mass 1 in [0, 2), nothing above.
        let masses: Vec<f64> = (0..30).map(|k| if k < 20 { 1.0 } else { 0.0 }).collect();
        let up = half_density_surface(0.05, 0.1, &masses, 1.0).unwrap();
        assert!((up - 2.0).abs() < 1e-12, "{up}");
        let down = half_density_surface(0.05, 0.1, &masses, -1.0).unwrap();
        assert!((down - 0.0).abs() < 1e-12, "{down}");
        // Too thin for a bulk value.
        assert_eq!(half_density_surface(0.05, 0.1, &[1.0, 1.0, 1.0], 1.0), None);
    }
}
