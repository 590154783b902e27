//! Structural checks of an annealed silica (thesis section 3.2.2 states the result: "the
//! experimental bulk mass density of 2.2 g/cm³", a pore along z): mass density, the Si–O pair
//! distribution and its first peak, the O–Si–O and Si–O–Si angle distributions, the fraction of
//! fourfold Si and the free radius of the pore. Vitreous SiO₂ has Si–O ≈ 1.62 Å, O–Si–O ≈ 109.5°
//! (a tetrahedron) and a broad Si–O–Si distribution peaked near 144° (R. L. Mozzi and
//! B. E. Warren, J. Appl. Cryst. 2, 164 (1969)); BKS glasses come close to these (Vollmayr, Kob &
//! Binder 1996).
//!
//! # Definitions (our choices where a check needs one)
//! - **Neighbours**: an Si and an O are bonded when closer than [`SI_O_NEIGHBOUR_CUTOFF_NM`],
//!   2.35 Å, in the gap of g_SiO after its first peak (at 1.6 Å; the second Si–O shell lies
//!   beyond 3.5 Å, and g_SiO(2.35 Å) = 0 in the anneals of tests/annealing.rs and
//!   examples/silica_anneal.rs). The angles and the coordination use these bonds.
//! - **Mass density**: the atoms' mass over a volume; [`SilicaChecks`] gives it over the whole
//!   box and over the box less the pore cylinder of the measured free radius.
//! - **Pore free radius**: the smallest lateral distance (minimum image) of any atom from the pore
//!   axis: the radius of the widest empty cylinder about the axis.
//! - **g(r)**: the number of b atoms in the shell [r, r + dr) around each a atom, over the shell's
//!   volume times the mean density of b in the box.
//!
//! Units: nm, degrees, g/cm³.

use std::f64::consts::PI;

use crate::buckingham::BksSpecies;
use crate::cell_list::CellList;
use crate::pairlist::minimum_image;
use crate::vector::{Vec3, dot, norm, sub};

/// Si–O pairs closer than this are bonded neighbours, nm (2.35 Å, module documentation).
pub const SI_O_NEIGHBOUR_CUTOFF_NM: f64 = 0.235;

/// g/cm³ per amu/nm³ (1 amu = 1.660 539 066 60 × 10⁻²⁴ g, 1 nm³ = 10⁻²¹ cm³).
pub const G_PER_CM3_PER_AMU_PER_NM3: f64 = 1.660_539_066_60e-3;

/// The mass of `species` over `volume_nm3`, g/cm³.
pub fn mass_density_g_per_cm3(species: &[BksSpecies], volume_nm3: f64) -> f64 {
    let mass_amu: f64 = species.iter().map(|s| s.mass_amu()).sum();
    mass_amu / volume_nm3 * G_PER_CM3_PER_AMU_PER_NM3
}

/// A radial distribution function on bins of equal width.
#[derive(Clone, Debug, PartialEq)]
pub struct PairDistribution {
    pub bin_nm: f64,
    /// The centre of each bin, nm.
    pub r_nm: Vec<f64>,
    pub g: Vec<f64>,
}

impl PairDistribution {
    /// The centre of the highest bin, nm.
    pub fn first_peak_nm(&self) -> f64 {
        let peak = (self.g.iter().enumerate())
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        self.r_nm[peak]
    }

    /// g in the bin holding `r_nm` (0 beyond the last bin).
    pub fn at(&self, r_nm: f64) -> f64 {
        let bin = (r_nm / self.bin_nm) as usize;
        self.g.get(bin).copied().unwrap_or(0.0)
    }
}

/// g_ab(r) from 0 to `r_max_nm` (at most half the shortest box edge) in bins of `bin_nm`.
pub fn pair_distribution(
    species: &[BksSpecies],
    positions: &[Vec3],
    box_nm: Vec3,
    pair: [BksSpecies; 2],
    r_max_nm: f64,
    bin_nm: f64,
) -> Result<PairDistribution, String> {
    let cells = CellList::new(positions, box_nm, r_max_nm)?;
    let n_bins = (r_max_nm / bin_nm).floor() as usize;
    let mut counts = vec![0.0; n_bins];
    let count_of = |s: BksSpecies| species.iter().filter(|&&t| t == s).count() as f64;
    let (n_a, n_b) = (count_of(pair[0]), count_of(pair[1]));
    for (i, &ri) in positions.iter().enumerate() {
        if species[i] != pair[0] {
            continue;
        }
        cells.for_each_candidate(ri, |j| {
            if j == i || species[j] != pair[1] {
                return;
            }
            let r = norm(minimum_image(sub(positions[j], ri), box_nm));
            let bin = (r / bin_nm) as usize;
            if r < r_max_nm && bin < n_bins {
                counts[bin] += 1.0;
            }
        });
    }
    let volume = box_nm.iter().product::<f64>();
    let density_b = n_b / volume;
    let r_nm: Vec<f64> = (0..n_bins).map(|k| (k as f64 + 0.5) * bin_nm).collect();
    let g = (counts.iter().enumerate())
        .map(|(k, &c)| {
            let (inner, outer) = (k as f64 * bin_nm, (k + 1) as f64 * bin_nm);
            let shell = 4.0 / 3.0 * PI * (outer.powi(3) - inner.powi(3));
            c / (n_a * density_b * shell)
        })
        .collect();
    Ok(PairDistribution { bin_nm, r_nm, g })
}

/// For every atom, its bonded neighbours of the other species (Si–O closer than `cutoff_nm`), in
/// ascending index.
pub fn silicon_oxygen_neighbours(
    species: &[BksSpecies],
    positions: &[Vec3],
    box_nm: Vec3,
    cutoff_nm: f64,
) -> Result<Vec<Vec<usize>>, String> {
    let cells = CellList::new(positions, box_nm, cutoff_nm)?;
    Ok((positions.iter().enumerate())
        .map(|(i, &ri)| {
            let mut bonded = Vec::new();
            cells.for_each_candidate(ri, |j| {
                if species[j] != species[i]
                    && norm(minimum_image(sub(positions[j], ri), box_nm)) < cutoff_nm
                {
                    bonded.push(j);
                }
            });
            bonded.sort_unstable();
            bonded
        })
        .collect())
}

/// The angles (degrees) at every atom of `centre` species between each pair of its bonded
/// neighbours: O–Si–O at Si, Si–O–Si at O.
pub fn bond_angles_deg(
    species: &[BksSpecies],
    positions: &[Vec3],
    box_nm: Vec3,
    neighbours: &[Vec<usize>],
    centre: BksSpecies,
) -> Vec<f64> {
    let mut angles = Vec::new();
    for (i, bonded) in neighbours.iter().enumerate() {
        if species[i] != centre {
            continue;
        }
        for (k, &j) in bonded.iter().enumerate() {
            let a = minimum_image(sub(positions[j], positions[i]), box_nm);
            for &l in &bonded[k + 1..] {
                let b = minimum_image(sub(positions[l], positions[i]), box_nm);
                let cosine = (dot(a, b) / (norm(a) * norm(b))).clamp(-1.0, 1.0);
                angles.push(cosine.acos().to_degrees());
            }
        }
    }
    angles
}

/// A normalised histogram of angles from 0 to 180°.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleDistribution {
    pub bin_deg: f64,
    /// The fraction of the angles in each bin (summing to 1).
    pub fraction: Vec<f64>,
    pub mean_deg: f64,
    /// The centre of the most populated bin.
    pub most_probable_deg: f64,
    pub count: usize,
}

impl AngleDistribution {
    pub fn new(angles_deg: &[f64], bin_deg: f64) -> Self {
        let n_bins = (180.0 / bin_deg).ceil() as usize;
        let mut fraction = vec![0.0; n_bins];
        let weight = 1.0 / angles_deg.len().max(1) as f64;
        for &angle in angles_deg {
            fraction[((angle / bin_deg) as usize).min(n_bins - 1)] += weight;
        }
        let peak = (fraction.iter().enumerate())
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        Self {
            bin_deg,
            mean_deg: angles_deg.iter().sum::<f64>() * weight,
            most_probable_deg: (peak as f64 + 0.5) * bin_deg,
            fraction,
            count: angles_deg.len(),
        }
    }
}

/// The smallest lateral distance of any atom from the axis at `axis_xy_nm`, nm.
pub fn pore_free_radius_nm(positions: &[Vec3], box_nm: Vec3, axis_xy_nm: [f64; 2]) -> f64 {
    (positions.iter())
        .map(|r| {
            norm(minimum_image(
                [r[0] - axis_xy_nm[0], r[1] - axis_xy_nm[1], 0.0],
                box_nm,
            ))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Every check of the module on one structure.
#[derive(Clone, Debug, PartialEq)]
pub struct SilicaChecks {
    pub n_silicon: usize,
    pub n_oxygen: usize,
    /// Mass over the box volume, g/cm³.
    pub box_density_g_per_cm3: f64,
    /// Mass over the box less the pore cylinder (free radius × box height), g/cm³; the box
    /// density where there is no pore.
    pub density_outside_pore_g_per_cm3: f64,
    pub silicon_oxygen_rdf: PairDistribution,
    pub silicon_oxygen_first_peak_nm: f64,
    /// Fraction of Si with exactly 4 O within [`SI_O_NEIGHBOUR_CUTOFF_NM`].
    pub fraction_fourfold_silicon: f64,
    /// Mean number of O within the cutoff of an Si.
    pub mean_silicon_coordination: f64,
    pub o_si_o: AngleDistribution,
    pub si_o_si: AngleDistribution,
    /// None without a pore.
    pub pore_free_radius_nm: Option<f64>,
}

/// The checks of `positions` in `box_nm`, the pore (if any) about `pore_axis_xy_nm`.
pub fn check_silica(
    species: &[BksSpecies],
    positions: &[Vec3],
    box_nm: Vec3,
    pore_axis_xy_nm: Option<[f64; 2]>,
) -> Result<SilicaChecks, String> {
    let n_silicon = species
        .iter()
        .filter(|&&s| s == BksSpecies::Silicon)
        .count();
    let n_oxygen = species.len() - n_silicon;
    let volume = box_nm.iter().product::<f64>();
    let pore_free_radius_nm =
        pore_axis_xy_nm.map(|axis| pore_free_radius_nm(positions, box_nm, axis));
    let pore_volume = pore_free_radius_nm.map_or(0.0, |r| PI * r * r * box_nm[2]);
    let r_max = (0.5 * box_nm.iter().copied().fold(f64::INFINITY, f64::min)).min(1.0);
    let rdf = pair_distribution(
        species,
        positions,
        box_nm,
        [BksSpecies::Silicon, BksSpecies::Oxygen],
        r_max,
        0.002,
    )?;
    let neighbours =
        silicon_oxygen_neighbours(species, positions, box_nm, SI_O_NEIGHBOUR_CUTOFF_NM)?;
    let coordination: Vec<usize> = (neighbours.iter().zip(species))
        .filter(|(_, s)| **s == BksSpecies::Silicon)
        .map(|(bonded, _)| bonded.len())
        .collect();
    let per_silicon = 1.0 / n_silicon.max(1) as f64;
    let angles = |centre| {
        AngleDistribution::new(
            &bond_angles_deg(species, positions, box_nm, &neighbours, centre),
            2.0,
        )
    };
    Ok(SilicaChecks {
        n_silicon,
        n_oxygen,
        box_density_g_per_cm3: mass_density_g_per_cm3(species, volume),
        density_outside_pore_g_per_cm3: mass_density_g_per_cm3(species, volume - pore_volume),
        silicon_oxygen_first_peak_nm: rdf.first_peak_nm(),
        silicon_oxygen_rdf: rdf,
        fraction_fourfold_silicon: coordination.iter().filter(|&&c| c == 4).count() as f64
            * per_silicon,
        mean_silicon_coordination: coordination.iter().sum::<usize>() as f64 * per_silicon,
        o_si_o: angles(BksSpecies::Silicon),
        si_o_si: angles(BksSpecies::Oxygen),
        pore_free_radius_nm,
    })
}
