//! Scenes assembled from parts for the supported bilayers of thesis sections 3.3.2 and 3.3.3:
//! a silica slab in water ("hydrated silica", Fig. 3.4) and a bilayer with its water above the
//! slab at a chosen silica–bilayer separation z′ (Eq. 3.2; "run A" starts at 16 Å, SP14 is
//! 13.9 Å), the rest of the box filled with water.
//!
//! The thesis says only that "the hydrated bilayer and silica systems were combined"
//! (chapter3.md, the SP composition); every rule below is ours, in the spirit of VMD's
//! `solvate` and of the NAMD nanopore tutorials:
//!
//! 1. **The slab** is made whole along z about the circular mean of its atoms' z and centred
//!    between its two 50 % mass-density surfaces ([`crate::mass_profile`], the
//!    surface Eq. 3.2 measures from), so that its faces lie at ±h, as in the thesis's SP frame
//!    (silica surface at z = 12.3 Å for a slab of about 25 Å). Its lateral positions are
//!    stretched to the bilayer's box, which its own lateral edges may miss by at most
//!    [`MAX_LATERAL_MISMATCH`].
//! 2. **The bilayer** (its lipids: every residue that is not water) is made whole and moved
//!    along z so that the mean z of the phosphorus atoms of its lower leaflet lies z′ above the
//!    slab's upper surface. A lipid atom within the solute clearance of a silica atom is an
//!    error: z′ is too small for this slab.
//! 3. **Waters**: first the bilayer's own (equilibrated with its headgroups), moved with it,
//!    each taken whole in the bilayer's box window centred on the bilayer; then a periodic
//!    water box tiled over the whole new box. In that order, a water is placed unless one of
//!    its atoms lies within the solute clearance (default 2.4 Å, VMD `solvate`'s) of a silica
//!    atom (or, for a water of the fill, of a lipid atom: the bilayer's own waters are
//!    equilibrated with its headgroups), or its oxygen within the water clearance (default 2.3 Å, below
//!    TIP3P's first O–O distance) of an already placed water's oxygen. Distances are minimum
//!    image in the new box. The pore of the slab and the space between slab and bilayer fill
//!    by the same rule, so the number of waters trapped at a given z′ is what the rule gives.
//! 4. **The output** lists lipids (chain L), waters (chain W, residue HOH), silica (chain S),
//!    each molecule whole and placed by its first atom in [0, L_z): z = 0 lies half the water
//!    outside the slab–bilayer gap below the slab's lower surface (without a bilayer, half the
//!    box below the slab's centre), so coordinate selections, which wrap positions into the
//!    box, see the scene as written (the thesis's SP frame, silica centred at 0, has the box
//!    from about −19 to 103 Å; ours is that frame moved up by the window's lower edge, which
//!    the composition reports as the slab's centre). Residues are renumbered from 1 in each
//!    chain and the inputs' bonds (CONECT) are kept.
//!
//! Units: nm, as [`PdbStructure`].

use crate::cell_list::CellList;
use crate::mass_profile::half_density_surface;
use crate::pairlist::minimum_image;
use crate::pdb::{PdbAtom, PdbStructure};
use crate::selection::WATER_RESIDUE_NAMES;
use crate::vector::Vec3;

/// The largest relative difference between the slab's and the bilayer's lateral edges that the
/// slab is stretched over.
pub const MAX_LATERAL_MISMATCH: f64 = 0.02;

/// Width of the slabs of the silica's mass profile, nm (that of the membrane observables).
pub const SURFACE_PROFILE_BIN_NM: f64 = 0.1;

/// VMD `solvate`'s default distance between a placed water's atoms and the solute, nm.
pub const DEFAULT_SOLUTE_CLEARANCE_NM: f64 = 0.24;

/// Our default oxygen–oxygen distance below which a water is not placed, nm.
pub const DEFAULT_WATER_CLEARANCE_NM: f64 = 0.23;

/// What to assemble.
#[derive(Clone, Debug)]
pub struct AssemblyRequest<'a> {
    /// A silica slab lying across z with its box (lateral edges periodic), atoms Si and O.
    pub slab: &'a PdbStructure,
    /// A bilayer across z with its box, and the wanted z′, nm; None for hydrated silica.
    pub bilayer: Option<(&'a PdbStructure, f64)>,
    /// A periodic box of water (residues of three atoms, oxygen first) to fill with.
    pub water: &'a PdbStructure,
    pub box_z_nm: f64,
    pub solute_clearance_nm: f64,
    pub water_clearance_nm: f64,
}

/// What was built, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Assembly {
    pub structure: PdbStructure,
    pub composition: Composition,
}

/// The counts and heights of an assembly (z in the output's coordinates, [0, L_z), nm).
#[derive(Clone, Debug, PartialEq)]
pub struct Composition {
    pub lipids: usize,
    pub lipid_atoms: usize,
    pub silicon: usize,
    pub silica_oxygen: usize,
    pub waters: usize,
    /// The bilayer's waters kept, and those dropped for overlapping silica or their own image.
    pub waters_from_bilayer: usize,
    pub bilayer_waters_dropped: usize,
    pub waters_added: usize,
    /// The slab's 50 % surfaces.
    pub silica_surface_lower_nm: f64,
    pub silica_surface_upper_nm: f64,
    /// Mean z of the lower leaflet's phosphorus atoms, and z′ as built (None without bilayer).
    pub lower_leaflet_phosphorus_z_nm: Option<f64>,
    pub separation_nm: Option<f64>,
    /// Waters whose oxygen lies between the upper silica surface and the lower leaflet's mean
    /// phosphorus z (the thesis's reading of the trapped water; None without bilayer).
    pub waters_between: Option<usize>,
    /// Waters whose oxygen lies between the slab's two surfaces (in its pore).
    pub waters_in_slab: usize,
    /// The factors the slab's x and y were stretched by.
    pub slab_lateral_stretch: [f64; 2],
    pub box_nm: Vec3,
    /// The slab's centre (midway between its surfaces): the output's z = 0 is the lower edge
    /// of the window the molecules are placed in.
    pub slab_centre_z_nm: f64,
}

fn is_water(residue_name: &str) -> bool {
    WATER_RESIDUE_NAMES.contains(&residue_name)
}

/// One molecule being placed: its atoms (copied from the source, positions whole) and its
/// bonds in local indices.
struct Molecule {
    atoms: Vec<PdbAtom>,
    bonds: Vec<[usize; 2]>,
}

/// The residues of `structure` as whole molecules (each atom at the minimum image of the
/// residue's first atom), with their internal bonds.
fn molecules(structure: &PdbStructure, box_nm: Vec3) -> Vec<Molecule> {
    let mut residue_of = vec![0usize; structure.atoms.len()];
    for (k, residue) in structure.residues.iter().enumerate() {
        for i in residue.atoms.clone() {
            residue_of[i] = k;
        }
    }
    let mut out: Vec<Molecule> = (structure.residues.iter())
        .map(|residue| {
            let first = structure.atoms[residue.atoms.start].position_nm;
            let atoms = (residue.atoms.clone())
                .map(|i| {
                    let mut atom = structure.atoms[i].clone();
                    let d = minimum_image(crate::vector::sub(atom.position_nm, first), box_nm);
                    atom.position_nm = crate::vector::add(first, d);
                    atom
                })
                .collect();
            Molecule {
                atoms,
                bonds: Vec::new(),
            }
        })
        .collect();
    for &[i, j] in &structure.bonds {
        let k = residue_of[i];
        if residue_of[j] == k {
            let start = structure.residues[k].atoms.start;
            out[k].bonds.push([i - start, j - start]);
        }
    }
    out
}

fn translate(molecule: &mut Molecule, shift: Vec3) {
    for atom in &mut molecule.atoms {
        atom.position_nm = crate::vector::add(atom.position_nm, shift);
    }
}

/// The circular mean of `values` on a period of `period`.
fn circular_mean(values: impl Iterator<Item = f64>, period: f64) -> f64 {
    let (mut c, mut s) = (0.0, 0.0);
    for v in values {
        let angle = std::f64::consts::TAU * v / period;
        c += angle.cos();
        s += angle.sin();
    }
    period * s.atan2(c) / std::f64::consts::TAU
}

fn box_of(structure: &PdbStructure, what: &str) -> Result<Vec3, String> {
    structure
        .box_nm
        .ok_or_else(|| format!("the {what} has no box (CRYST1)"))
}

/// A slab placed for the assembly.
struct PlacedSlab {
    atoms: Vec<PdbAtom>,
    /// Its 50 % surfaces (lower, upper), nm.
    surfaces_nm: [f64; 2],
    /// The factors x and y were stretched by.
    lateral_stretch: [f64; 2],
}

/// The slab's atoms whole along z and centred between its 50 % surfaces, x and y stretched
/// to `lateral_nm`.
fn place_slab(slab: &PdbStructure, lateral_nm: [f64; 2]) -> Result<PlacedSlab, String> {
    let box_nm = box_of(slab, "slab")?;
    if let Some(atom) = (slab.atoms.iter()).find(|a| !matches!(a.element.as_str(), "SI" | "O")) {
        return Err(format!(
            "slab atom {} ({} {}) is not silicon or oxygen",
            atom.serial, atom.residue_name, atom.name
        ));
    }
    let stretch = [0, 1].map(|a| lateral_nm[a] / box_nm[a]);
    if let Some(a) = (0..2).find(|&a| (stretch[a] - 1.0).abs() > MAX_LATERAL_MISMATCH) {
        return Err(format!(
            "the slab's {} edge, {:.3} nm, differs from the bilayer's {:.3} nm by more than {} %",
            ["x", "y"][a],
            box_nm[a],
            lateral_nm[a],
            100.0 * MAX_LATERAL_MISMATCH
        ));
    }
    let centre = circular_mean(slab.atoms.iter().map(|a| a.position_nm[2]), box_nm[2]);
    let mut atoms = slab.atoms.clone();
    for atom in &mut atoms {
        let r = atom.position_nm;
        let z = centre + minimum_image([0.0, 0.0, r[2] - centre], box_nm)[2];
        atom.position_nm = [
            r[0].rem_euclid(box_nm[0]) * stretch[0],
            r[1].rem_euclid(box_nm[1]) * stretch[1],
            z,
        ];
    }
    let z_min = atoms
        .iter()
        .map(|a| a.position_nm[2])
        .fold(f64::INFINITY, f64::min);
    let z_max = (atoms.iter().map(|a| a.position_nm[2])).fold(f64::NEG_INFINITY, f64::max);
    let w = SURFACE_PROFILE_BIN_NM;
    let bins = ((z_max - z_min) / w).floor() as usize + 1;
    let mut masses = vec![0.0; bins];
    for atom in &atoms {
        let k = (((atom.position_nm[2] - z_min) / w) as usize).min(bins - 1);
        masses[k] += match atom.element.as_str() {
            "SI" => crate::buckingham::SILICON_MASS_AMU,
            _ => crate::buckingham::OXYGEN_MASS_AMU,
        };
    }
    let first_centre = z_min + 0.5 * w;
    let surface = |direction| {
        half_density_surface(first_centre, w, &masses, direction).ok_or_else(|| {
            format!(
                "the slab is too thin for a bulk density: its middle half spans fewer than {} \
                 slabs of {w} nm",
                crate::mass_profile::MIN_BULK_SLABS
            )
        })
    };
    let (lower, upper) = (surface(-1.0)?, surface(1.0)?);
    let middle = 0.5 * (lower + upper);
    for atom in &mut atoms {
        atom.position_nm[2] -= middle;
    }
    Ok(PlacedSlab {
        atoms,
        surfaces_nm: [lower - middle, upper - middle],
        lateral_stretch: stretch,
    })
}

/// The lipids of `bilayer` whole, moved so that the lower leaflet's mean phosphorus z lies at
/// `target_z_nm`; its waters whole in the window of its box centred on it, moved alike.
/// Returns (lipids, waters, lower leaflet's mean P z).
fn place_bilayer(
    bilayer: &PdbStructure,
    target_z_nm: f64,
) -> Result<(Vec<Molecule>, Vec<Molecule>, f64), String> {
    let box_nm = box_of(bilayer, "bilayer")?;
    let (waters, lipids): (Vec<Molecule>, Vec<Molecule>) = molecules(bilayer, box_nm)
        .into_iter()
        .partition(|m| is_water(&m.atoms[0].residue_name));
    let phosphorus: Vec<f64> = (lipids.iter())
        .flat_map(|m| m.atoms.iter().filter(|a| a.element == "P"))
        .map(|a| a.position_nm[2])
        .collect();
    if phosphorus.is_empty() {
        return Err("the bilayer has no lipid phosphorus atom (element P)".into());
    }
    let centre = circular_mean(phosphorus.iter().copied(), box_nm[2]);
    let unwrapped = |z: f64| centre + minimum_image([0.0, 0.0, z - centre], box_nm)[2];
    let lower: Vec<f64> = (phosphorus.iter().map(|&z| unwrapped(z)))
        .filter(|&z| z < centre)
        .collect();
    if lower.is_empty() {
        return Err("the bilayer has no phosphorus below its centre (no lower leaflet)".into());
    }
    let lower_p = lower.iter().sum::<f64>() / lower.len() as f64;
    let shift_z = target_z_nm - lower_p;
    let place = |mut molecules: Vec<Molecule>| -> Vec<Molecule> {
        for m in &mut molecules {
            let z = m.atoms[0].position_nm[2];
            translate(m, [0.0, 0.0, unwrapped(z) - z + shift_z]);
        }
        molecules
    };
    Ok((place(lipids), place(waters), target_z_nm))
}

/// The candidate waters of `water` (a periodic box) tiled over `box_nm` from z = `z_lower`:
/// every water whose oxygen falls inside the box window.
fn tiled_waters(water: &PdbStructure, box_nm: Vec3, z_lower: f64) -> Result<Vec<Molecule>, String> {
    let tile = box_of(water, "water box")?;
    let source = molecules(water, tile);
    if let Some(m) = source
        .iter()
        .find(|m| m.atoms.len() != 3 || m.atoms[0].element != "O")
    {
        return Err(format!(
            "the water box's residue {} {} is not a three-atom water with its oxygen first",
            m.atoms[0].residue_name, m.atoms[0].residue_number
        ));
    }
    let counts = [0, 1, 2].map(|a| (box_nm[a] / tile[a]).ceil() as usize);
    let mut out = Vec::new();
    for ix in 0..counts[0] {
        for iy in 0..counts[1] {
            for iz in 0..counts[2] {
                let origin = [
                    ix as f64 * tile[0],
                    iy as f64 * tile[1],
                    z_lower + iz as f64 * tile[2],
                ];
                for m in &source {
                    let o = m.atoms[0].position_nm;
                    let wrapped: Vec3 = std::array::from_fn(|a| o[a].rem_euclid(tile[a]));
                    let at: Vec3 = std::array::from_fn(|a| origin[a] + wrapped[a]);
                    let inside = (0..2).all(|a| at[a] < box_nm[a]) && at[2] < z_lower + box_nm[2];
                    if inside {
                        let mut copy = Molecule {
                            atoms: m.atoms.clone(),
                            bonds: m.bonds.clone(),
                        };
                        translate(&mut copy, crate::vector::sub(at, o));
                        out.push(copy);
                    }
                }
            }
        }
    }
    Ok(out)
}

fn distance2(a: Vec3, b: Vec3, box_nm: Vec3) -> f64 {
    let d = minimum_image(crate::vector::sub(a, b), box_nm);
    crate::vector::dot(d, d)
}

/// Assembles the scene of `request` (module documentation).
pub fn assemble(request: &AssemblyRequest) -> Result<Assembly, String> {
    let AssemblyRequest {
        slab,
        bilayer,
        water,
        box_z_nm,
        solute_clearance_nm,
        water_clearance_nm,
    } = *request;
    let lateral = match bilayer {
        Some((b, _)) => {
            let edges = box_of(b, "bilayer")?;
            [edges[0], edges[1]]
        }
        None => {
            let edges = box_of(slab, "slab")?;
            [edges[0], edges[1]]
        }
    };
    let box_nm = [lateral[0], lateral[1], box_z_nm];
    let PlacedSlab {
        atoms: silica,
        surfaces_nm: surfaces,
        lateral_stretch: stretch,
    } = place_slab(slab, lateral)?;
    let silica_extent = (silica.iter().map(|a| a.position_nm[2])).fold(f64::NEG_INFINITY, f64::max)
        - (silica.iter().map(|a| a.position_nm[2])).fold(f64::INFINITY, f64::min);
    if !(box_z_nm.is_finite() && box_z_nm > silica_extent + 2.0 * solute_clearance_nm) {
        return Err(format!(
            "the box's z edge {box_z_nm} nm does not hold the slab ({silica_extent:.3} nm of \
             atoms) and water"
        ));
    }
    let (lipids, bilayer_waters, lower_p) = match bilayer {
        Some((b, separation_nm)) => {
            let (l, w, p) = place_bilayer(b, surfaces[1] + separation_nm)?;
            (l, w, Some(p))
        }
        None => (Vec::new(), Vec::new(), None),
    };
    // The z window: half the water outside the slab–bilayer region lies below the slab.
    let top_of_solute = (lipids.iter().flat_map(|m| &m.atoms))
        .map(|a| a.position_nm[2])
        .fold(surfaces[1], f64::max);
    let outside = surfaces[0] + box_z_nm - top_of_solute;
    let window_lower = surfaces[0] - 0.5 * outside;

    let solute: Vec<Vec3> = (lipids.iter().flat_map(|m| &m.atoms))
        .chain(&silica)
        .map(|a| a.position_nm)
        .collect();
    let lipid_atoms: usize = lipids.iter().map(|m| m.atoms.len()).sum();
    let solute_cells = CellList::new(&solute, box_nm, solute_clearance_nm)?;
    let clear2 = solute_clearance_nm * solute_clearance_nm;
    // Lipid against silica: z′ too small for this slab.
    for (i, &r) in solute[..lipid_atoms].iter().enumerate() {
        let mut clash = None;
        solute_cells.for_each_candidate(r, |j| {
            if j >= lipid_atoms && clash.is_none() && distance2(r, solute[j], box_nm) < clear2 {
                clash = Some(j);
            }
        });
        if let Some(j) = clash {
            let lipid = (lipids.iter().flat_map(|m| &m.atoms))
                .nth(i)
                .expect("lipid atom");
            let s = &silica[j - lipid_atoms];
            return Err(format!(
                "lipid atom {} {} {} lies {:.2} Å from silica atom {} {}: z′ is too small for \
                 this slab (a clearance of {:.1} Å is needed)",
                lipid.residue_name,
                lipid.residue_number,
                lipid.name,
                distance2(r, solute[j], box_nm).sqrt() * 10.0,
                s.residue_name,
                s.residue_number,
                solute_clearance_nm * 10.0
            ));
        }
    }
    let n_bilayer_waters = bilayer_waters.len();
    let candidates: Vec<Molecule> = bilayer_waters
        .into_iter()
        .chain(tiled_waters(water, box_nm, window_lower)?)
        .collect();
    let oxygens: Vec<Vec3> = candidates.iter().map(|m| m.atoms[0].position_nm).collect();
    let oxygen_cells = CellList::new(&oxygens, box_nm, water_clearance_nm)?;
    let water_clear2 = water_clearance_nm * water_clearance_nm;
    let mut placed = vec![false; candidates.len()];
    for (k, m) in candidates.iter().enumerate() {
        // The bilayer's own waters are equilibrated with its lipids: only silica removes them.
        let first_solute = if k < n_bilayer_waters { lipid_atoms } else { 0 };
        let touches_solute = m.atoms.iter().any(|a| {
            let mut near = false;
            solute_cells.for_each_candidate(a.position_nm, |j| {
                near |= j >= first_solute && distance2(a.position_nm, solute[j], box_nm) < clear2;
            });
            near
        });
        if touches_solute {
            continue;
        }
        let mut crowded = false;
        oxygen_cells.for_each_candidate(oxygens[k], |j| {
            crowded |= placed[j] && distance2(oxygens[k], oxygens[j], box_nm) < water_clear2;
        });
        placed[k] = !crowded;
    }
    let waters: Vec<&Molecule> = (candidates.iter().zip(&placed))
        .filter(|(_, p)| **p)
        .map(|(m, _)| m)
        .collect();
    let waters_from_bilayer = placed[..n_bilayer_waters].iter().filter(|p| **p).count();

    // Output: molecules placed in the window by their first atom.
    let mut atoms = Vec::new();
    let mut bonds = Vec::new();
    let mut push = |molecule: &Molecule, chain: &str, number: usize, residue_name: &str| {
        let first = atoms.len();
        let z0 = molecule.atoms[0].position_nm[2];
        let shift_z = (z0 - window_lower).rem_euclid(box_z_nm) - z0;
        let xy: [f64; 2] = std::array::from_fn(|a| {
            let x0 = molecule.atoms[0].position_nm[a];
            x0.rem_euclid(box_nm[a]) - x0
        });
        for atom in &molecule.atoms {
            let r = atom.position_nm;
            atoms.push(PdbAtom {
                serial: atoms.len() as i64 + 1,
                chain: chain.to_string(),
                residue_number: number as i64,
                residue_name: residue_name.to_string(),
                position_nm: [r[0] + xy[0], r[1] + xy[1], r[2] + shift_z],
                ..atom.clone()
            });
        }
        bonds.extend(molecule.bonds.iter().map(|&[i, j]| [first + i, first + j]));
    };
    for (k, m) in lipids.iter().enumerate() {
        push(m, "L", k + 1, &m.atoms[0].residue_name);
    }
    for (k, m) in waters.iter().enumerate() {
        push(m, "W", k + 1, "HOH");
    }
    let silica_molecules = silica_as_molecules(slab, silica);
    for (k, m) in silica_molecules.iter().enumerate() {
        push(m, "S", k + 1, &m.atoms[0].residue_name);
    }
    // Bonds between silica residues (each atom its own residue) from the slab's CONECT.
    let silica_first = atoms.len() - slab.atoms.len();
    bonds.extend(
        (slab.bonds.iter())
            .filter(|[i, j]| residue_index(slab, *i) != residue_index(slab, *j))
            .map(|&[i, j]| [silica_first + i, silica_first + j]),
    );
    bonds.sort_unstable();

    let oxygen_z = |m: &&Molecule| m.atoms[0].position_nm[2];
    let waters_between = lower_p.map(|p| {
        (waters.iter().map(oxygen_z))
            .filter(|&z| z > surfaces[1] && z < p)
            .count()
    });
    let waters_in_slab = (waters.iter().map(oxygen_z))
        .filter(|&z| z > surfaces[0] && z < surfaces[1])
        .count();
    let silicon = slab.atoms.iter().filter(|a| a.element == "SI").count();
    let composition = Composition {
        lipids: lipids.len(),
        lipid_atoms,
        silicon,
        silica_oxygen: slab.atoms.len() - silicon,
        waters: waters.len(),
        waters_from_bilayer,
        bilayer_waters_dropped: n_bilayer_waters - waters_from_bilayer,
        waters_added: waters.len() - waters_from_bilayer,
        silica_surface_lower_nm: surfaces[0] - window_lower,
        silica_surface_upper_nm: surfaces[1] - window_lower,
        lower_leaflet_phosphorus_z_nm: lower_p.map(|p| p - window_lower),
        separation_nm: lower_p.map(|p| p - surfaces[1]),
        waters_between,
        waters_in_slab,
        slab_lateral_stretch: stretch,
        box_nm,
        slab_centre_z_nm: -window_lower,
    };
    Ok(Assembly {
        structure: PdbStructure::from_atoms(atoms, Some(box_nm), bonds),
        composition,
    })
}

fn residue_index(structure: &PdbStructure, atom: usize) -> usize {
    structure.residues.partition_point(|r| r.atoms.end <= atom)
}

/// The placed slab atoms as the slab's residues, with the bonds inside each residue.
fn silica_as_molecules(slab: &PdbStructure, placed: Vec<PdbAtom>) -> Vec<Molecule> {
    let mut out: Vec<Molecule> = (slab.residues.iter())
        .map(|r| Molecule {
            atoms: placed[r.atoms.clone()].to_vec(),
            bonds: Vec::new(),
        })
        .collect();
    for &[i, j] in &slab.bonds {
        let k = residue_index(slab, i);
        if residue_index(slab, j) == k {
            let start = slab.residues[k].atoms.start;
            out[k].bonds.push([i - start, j - start]);
        }
    }
    out
}

/// z′ of an assembled `structure` whose atoms have moved (a minimisation): the mean z of the
/// lower leaflet's phosphorus atoms (chain L, below the mean of all) less the slab's upper
/// surface as built (the silica held in place). None without a bilayer.
pub fn separation_after(structure: &PdbStructure, built: &Composition) -> Option<f64> {
    let phosphorus: Vec<f64> = (structure.atoms.iter())
        .filter(|a| a.chain == "L" && a.element == "P")
        .map(|a| a.position_nm[2])
        .collect();
    if phosphorus.is_empty() {
        return None;
    }
    let centre = phosphorus.iter().sum::<f64>() / phosphorus.len() as f64;
    let lower: Vec<f64> = phosphorus.into_iter().filter(|&z| z < centre).collect();
    let mean = lower.iter().sum::<f64>() / lower.len().max(1) as f64;
    Some(mean - built.silica_surface_upper_nm)
}
