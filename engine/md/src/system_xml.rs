//! Reading an OpenMM System XML (`XmlSerializer` output, optionally gzipped): the ground truth of
//! what OpenMM's force field assigned, and the second input route besides ForceField XML + PDB.
//!
//! Supported forces, mapped onto [`System`]:
//! - `HarmonicBondForce`: bonds; one named `UreyBradley` goes to the Urey–Bradley list.
//! - `HarmonicAngleForce`, `PeriodicTorsionForce`.
//! - `CustomTorsionForce` with energy `k*(theta-theta0)^2` or [`WRAPPED_IMPROPER_ENERGY`] (CHARMM
//!   impropers; per-torsion k, theta0).
//! - `NonbondedForce`: charges; per-particle σ, ε (used when no CustomNonbondedForce carries the
//!   Lennard-Jones term); exceptions give exclusions and the 1-4 charge products (and 1-4 σ, ε when
//!   they carry them).
//! - `CustomNonbondedForce` with energy `acoef(type1, type2)/r^12 - bcoef(type1, type2)/r^6;`
//!   (OpenMM's CHARMM Lennard-Jones table) and `CustomBondForce` with
//!   `4*epsilon*((sigma/r)^12-(sigma/r)^6)` (its 1-4 Lennard-Jones).
//! - `CMAPTorsionForce` with no torsions and `CMMotionRemover` are accepted and carry nothing.
//!
//! Anything else (a CMAP torsion, another custom expression, a triclinic box) is refused with an
//! error naming it, rather than silently dropped.

use std::collections::BTreeMap;
use std::fmt;
use std::io::Read;
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use crate::system::{
    DistanceConstraint, HarmonicAngle, HarmonicBond, HarmonicImproper, LennardJonesTable, Pair14,
    PeriodicTorsion, System,
};

/// CHARMM's improper energy with ψ − ψ0 wrapped into [−π, π), as this engine computes it; needed
/// where ψ0 ≠ 0 (OpenMM's `k*(theta-theta0)^2` does not wrap). Read as an improper as well.
pub const WRAPPED_IMPROPER_ENERGY: &str = "k*dtheta^2; dtheta = theta-theta0-6.283185307179586*floor((theta-theta0+3.141592653589793)/6.283185307179586)";

#[derive(Debug, Clone, PartialEq)]
pub struct SystemXmlError(pub String);

impl fmt::Display for SystemXmlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "OpenMM System XML: {}", self.0)
    }
}

impl std::error::Error for SystemXmlError {}

fn error(message: impl Into<String>) -> SystemXmlError {
    SystemXmlError(message.into())
}

/// Reads a System XML file, plain or gzip-compressed; at most `max_decompressed_bytes` of XML
/// text are accepted (see [`parse_system_xml_bytes`]).
pub fn read_system_xml(path: &Path, max_decompressed_bytes: u64) -> Result<System, SystemXmlError> {
    let bytes = std::fs::read(path).map_err(|e| error(format!("{}: {e}", path.display())))?;
    parse_system_xml_bytes(&bytes, max_decompressed_bytes)
}

/// Parses System XML bytes, decompressing them first when they start with the gzip magic.
///
/// The XML text, decompressed, may be at most `max_decompressed_bytes` long: decompression
/// stops one byte past the limit with an error (a small gzip can unpack to gigabytes), and a
/// plain text longer than the limit is refused alike.
pub fn parse_system_xml_bytes(
    bytes: &[u8],
    max_decompressed_bytes: u64,
) -> Result<System, SystemXmlError> {
    let too_long = || {
        error(format!(
            "the decompressed System XML exceeds the limit of {max_decompressed_bytes} bytes"
        ))
    };
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut text = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .take(max_decompressed_bytes.saturating_add(1))
            .read_to_end(&mut text)
            .map_err(|e| error(format!("gzip: {e}")))?;
        if text.len() as u64 > max_decompressed_bytes {
            return Err(too_long());
        }
        let text =
            String::from_utf8(text).map_err(|e| error(format!("not UTF-8: {}", e.utf8_error())))?;
        parse_system_xml(&text)
    } else {
        if bytes.len() as u64 > max_decompressed_bytes {
            return Err(too_long());
        }
        parse_system_xml(std::str::from_utf8(bytes).map_err(|e| error(format!("not UTF-8: {e}")))?)
    }
}

/// The force being read, and what its child elements mean.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Section {
    None,
    Bonds { urey_bradley: bool },
    Angles,
    Torsions,
    Impropers,
    Nonbonded,
    TabulatedLennardJones,
    LennardJones14,
    Cmap,
    Ignored,
}

#[derive(Default)]
struct Reading {
    box_nm: [f64; 3],
    masses: Vec<f64>,
    constraints: Vec<DistanceConstraint>,
    bonds: Vec<HarmonicBond>,
    urey_bradley: Vec<HarmonicBond>,
    angles: Vec<HarmonicAngle>,
    torsions: Vec<PeriodicTorsion>,
    impropers: Vec<HarmonicImproper>,
    charges: Vec<f64>,
    /// Per-particle (σ, ε) of the NonbondedForce.
    particle_lj: Vec<(f64, f64)>,
    /// Exceptions: pair -> (charge product, σ, ε).
    exceptions: BTreeMap<[usize; 2], (f64, f64, f64)>,
    custom_lj_types: Vec<u16>,
    custom_lj_exclusions: Vec<[usize; 2]>,
    acoef: Vec<f64>,
    bcoef: Vec<f64>,
    table_size: usize,
    /// 1-4 Lennard-Jones from a CustomBondForce: pair -> (σ, ε).
    lj14: BTreeMap<[usize; 2], (f64, f64)>,
    /// Whether `<Value>` elements fill the A (acoef) or B (bcoef) table.
    filling_acoef: bool,
    cmap_torsions: usize,
}

struct Attributes<'a> {
    element: &'a BytesStart<'a>,
}

impl Attributes<'_> {
    fn text(&self, key: &str) -> Result<Option<String>, SystemXmlError> {
        for attribute in self.element.attributes() {
            let attribute = attribute.map_err(|e| error(format!("bad attribute: {e}")))?;
            if attribute.key.as_ref() == key.as_bytes() {
                let value = std::str::from_utf8(&attribute.value)
                    .map_err(|e| error(format!("attribute {key}: {e}")))?;
                return Ok(Some(value.to_string()));
            }
        }
        Ok(None)
    }

    fn string(&self, key: &str) -> Result<String, SystemXmlError> {
        self.text(key)?.ok_or_else(|| {
            error(format!(
                "<{}> lacks attribute {key}",
                String::from_utf8_lossy(self.element.name().as_ref())
            ))
        })
    }

    fn f64(&self, key: &str) -> Result<f64, SystemXmlError> {
        let text = self.string(key)?;
        text.parse()
            .map_err(|_| error(format!("attribute {key}={text:?} is not a number")))
    }

    fn index(&self, key: &str) -> Result<usize, SystemXmlError> {
        let text = self.string(key)?;
        text.parse()
            .map_err(|_| error(format!("attribute {key}={text:?} is not an index")))
    }
}

fn pair(i: usize, j: usize) -> [usize; 2] {
    [i.min(j), i.max(j)]
}

pub fn parse_system_xml(text: &str) -> Result<System, SystemXmlError> {
    let mut reader = Reader::from_str(text);
    let mut state = Reading::default();
    let mut section = Section::None;
    let mut in_particles = false;
    let mut in_exceptions = false;
    let mut in_exclusions = false;
    loop {
        let event = reader
            .read_event()
            .map_err(|e| error(format!("at byte {}: {e}", reader.buffer_position())))?;
        match event {
            Event::Eof => break,
            Event::End(end) => match end.name().as_ref() {
                b"Force" => section = Section::None,
                b"Particles" => in_particles = false,
                b"Exceptions" => in_exceptions = false,
                b"Exclusions" => in_exclusions = false,
                _ => {}
            },
            Event::Start(ref element) | Event::Empty(ref element) => {
                let is_start = matches!(event, Event::Start(_));
                let a = Attributes { element };
                match element.name().as_ref() {
                    b"Force" => {
                        section = force_section(&a)?;
                        if section == Section::Ignored && !is_start {
                            section = Section::None;
                        }
                    }
                    b"Particles" => in_particles = is_start,
                    b"Exceptions" => in_exceptions = is_start,
                    b"Exclusions" => in_exclusions = is_start,
                    b"A" => state.box_nm[0] = box_vector(&a, "x")?,
                    b"B" => state.box_nm[1] = box_vector(&a, "y")?,
                    b"C" => state.box_nm[2] = box_vector(&a, "z")?,
                    b"Particle" => read_particle(&mut state, section, in_particles, &a)?,
                    b"Constraint" => state.constraints.push(DistanceConstraint {
                        atoms: [a.index("p1")?, a.index("p2")?],
                        distance_nm: a.f64("d")?,
                    }),
                    b"Bond" => {
                        let atoms = [a.index("p1")?, a.index("p2")?];
                        match section {
                            Section::Bonds { urey_bradley } => {
                                let bond = HarmonicBond {
                                    atoms,
                                    length_nm: a.f64("d")?,
                                    k_kj_per_mol_nm2: a.f64("k")?,
                                };
                                if urey_bradley {
                                    state.urey_bradley.push(bond)
                                } else {
                                    state.bonds.push(bond)
                                }
                            }
                            Section::LennardJones14 => {
                                state.lj14.insert(
                                    pair(atoms[0], atoms[1]),
                                    (a.f64("param1")?, a.f64("param2")?),
                                );
                            }
                            _ => {}
                        }
                    }
                    b"Angle" if section == Section::Angles => state.angles.push(HarmonicAngle {
                        atoms: [a.index("p1")?, a.index("p2")?, a.index("p3")?],
                        angle_rad: a.f64("a")?,
                        k_kj_per_mol_rad2: a.f64("k")?,
                    }),
                    b"Torsion" => {
                        let atoms = [
                            a.index("p1")?,
                            a.index("p2")?,
                            a.index("p3")?,
                            a.index("p4")?,
                        ];
                        match section {
                            Section::Torsions => state.torsions.push(PeriodicTorsion {
                                atoms,
                                periodicity: a.index("periodicity")? as u32,
                                phase_rad: a.f64("phase")?,
                                k_kj_per_mol: a.f64("k")?,
                            }),
                            Section::Impropers => state.impropers.push(HarmonicImproper {
                                atoms,
                                k_kj_per_mol_rad2: a.f64("param1")?,
                                angle_rad: a.f64("param2")?,
                            }),
                            Section::Cmap => state.cmap_torsions += 1,
                            _ => {}
                        }
                    }
                    b"Exception" if section == Section::Nonbonded && in_exceptions => {
                        state.exceptions.insert(
                            pair(a.index("p1")?, a.index("p2")?),
                            (a.f64("q")?, a.f64("sig")?, a.f64("eps")?),
                        );
                    }
                    b"Exclusion" if section == Section::TabulatedLennardJones && in_exclusions => {
                        state
                            .custom_lj_exclusions
                            .push(pair(a.index("p1")?, a.index("p2")?));
                    }
                    b"Function" if section == Section::TabulatedLennardJones => {
                        let size = a.index("xsize")?;
                        if a.index("ysize")? != size {
                            return Err(error("Lennard-Jones table is not square"));
                        }
                        state.table_size = size;
                        let name = a.string("name")?;
                        if name != "acoef" && name != "bcoef" {
                            return Err(error(format!("unknown tabulated function {name}")));
                        }
                        state.filling_acoef = name == "acoef";
                    }
                    b"Value" if section == Section::TabulatedLennardJones => {
                        let v = a.f64("v")?;
                        if state.filling_acoef {
                            state.acoef.push(v)
                        } else {
                            state.bcoef.push(v)
                        }
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    }
    state.finish()
}

fn box_vector(a: &Attributes, axis: &str) -> Result<f64, SystemXmlError> {
    let others: Vec<&str> = ["x", "y", "z"].into_iter().filter(|x| *x != axis).collect();
    for other in others {
        if a.f64(other)? != 0.0 {
            return Err(error("triclinic boxes are not supported"));
        }
    }
    a.f64(axis)
}

fn force_section(a: &Attributes) -> Result<Section, SystemXmlError> {
    let kind = a.string("type")?;
    let name = a.text("name")?.unwrap_or_default();
    let energy = a.text("energy")?.unwrap_or_default().replace(' ', "");
    Ok(match kind.as_str() {
        "HarmonicBondForce" => Section::Bonds {
            urey_bradley: name == "UreyBradley",
        },
        "HarmonicAngleForce" => Section::Angles,
        "PeriodicTorsionForce" => Section::Torsions,
        "CustomTorsionForce"
            if energy == "k*(theta-theta0)^2"
                || energy == WRAPPED_IMPROPER_ENERGY.replace(' ', "") =>
        {
            Section::Impropers
        }
        "NonbondedForce" => Section::Nonbonded,
        "CustomNonbondedForce" if energy == "acoef(type1,type2)/r^12-bcoef(type1,type2)/r^6;" => {
            Section::TabulatedLennardJones
        }
        "CustomBondForce" if energy == "4*epsilon*((sigma/r)^12-(sigma/r)^6)" => {
            Section::LennardJones14
        }
        "CMAPTorsionForce" => Section::Cmap,
        "CMMotionRemover" => Section::Ignored,
        _ => {
            return Err(error(format!(
                "force {name:?} of type {kind} (energy {energy:?}) is not supported"
            )));
        }
    })
}

fn read_particle(
    state: &mut Reading,
    section: Section,
    in_particles: bool,
    a: &Attributes,
) -> Result<(), SystemXmlError> {
    match section {
        Section::None => state.masses.push(a.f64("mass")?),
        Section::Nonbonded if in_particles => {
            state.charges.push(a.f64("q")?);
            state.particle_lj.push((a.f64("sig")?, a.f64("eps")?));
        }
        Section::TabulatedLennardJones if in_particles => {
            let t = a.f64("param1")?;
            if t < 0.0 || t.fract() != 0.0 || t > u16::MAX as f64 {
                return Err(error(format!("Lennard-Jones type {t} is not an index")));
            }
            state.custom_lj_types.push(t as u16);
        }
        _ => {}
    }
    Ok(())
}

impl Reading {
    fn finish(self) -> Result<System, SystemXmlError> {
        let n = self.masses.len();
        if self.charges.len() != n {
            return Err(error(format!(
                "{} particles but the NonbondedForce has {} charges",
                n,
                self.charges.len()
            )));
        }
        if self.cmap_torsions > 0 {
            return Err(error(format!(
                "{} CMAP torsions: CMAP is not supported (DMPC and TIP3P need none)",
                self.cmap_torsions
            )));
        }
        let lennard_jones = if self.custom_lj_types.is_empty() {
            per_particle_table(&self.particle_lj)
        } else {
            if self.custom_lj_types.len() != n {
                return Err(error("Lennard-Jones types do not cover every particle"));
            }
            let size = self.table_size;
            if self.acoef.len() != size * size || self.bcoef.len() != size * size {
                return Err(error("Lennard-Jones tables are not xsize × ysize"));
            }
            if self.particle_lj.iter().any(|&(_, eps)| eps != 0.0) {
                return Err(error(
                    "Lennard-Jones in both the NonbondedForce and a CustomNonbondedForce",
                ));
            }
            if let Some(t) = self.custom_lj_types.iter().find(|&&t| t as usize >= size) {
                return Err(error(format!("Lennard-Jones type {t} outside the table")));
            }
            LennardJonesTable {
                type_of_atom: self.custom_lj_types,
                n_types: size,
                a_kj_nm12: self.acoef,
                b_kj_nm6: self.bcoef,
            }
        };
        let mut exclusions: Vec<[usize; 2]> = self.exceptions.keys().copied().collect();
        exclusions.extend(self.custom_lj_exclusions);
        exclusions.extend(self.lj14.keys().copied());
        exclusions.sort_unstable();
        exclusions.dedup();
        if let Some(p) = exclusions.iter().find(|p| p[1] >= n || p[0] == p[1]) {
            return Err(error(format!("exclusion {p:?} is not a pair of particles")));
        }
        let mut pairs14 = Vec::new();
        for (&atoms, &(charge_product, sigma, epsilon)) in &self.exceptions {
            let lj14 = self.lj14.get(&atoms).copied();
            let (sigma_nm, epsilon_kj_per_mol) = match lj14 {
                Some(lj) if epsilon == 0.0 => lj,
                Some(_) => {
                    return Err(error(format!(
                        "pair {atoms:?} has 1-4 Lennard-Jones in two forces"
                    )));
                }
                None => (sigma, epsilon),
            };
            if charge_product != 0.0 || epsilon_kj_per_mol != 0.0 {
                pairs14.push(Pair14 {
                    atoms,
                    charge_product_e2: charge_product,
                    sigma_nm,
                    epsilon_kj_per_mol,
                });
            }
        }
        for (&atoms, &(sigma_nm, epsilon_kj_per_mol)) in &self.lj14 {
            if !self.exceptions.contains_key(&atoms) && epsilon_kj_per_mol != 0.0 {
                pairs14.push(Pair14 {
                    atoms,
                    charge_product_e2: 0.0,
                    sigma_nm,
                    epsilon_kj_per_mol,
                });
            }
        }
        pairs14.sort_by_key(|p| p.atoms);
        Ok(System {
            box_nm: self.box_nm,
            masses_amu: self.masses,
            charges_e: self.charges,
            lennard_jones,
            bonds: self.bonds,
            urey_bradley: self.urey_bradley,
            angles: self.angles,
            torsions: self.torsions,
            impropers: self.impropers,
            pairs14,
            exclusions,
            constraints: self.constraints,
        })
    }
}

/// A type table from per-particle σ, ε: each distinct (σ, ε) becomes a type.
fn per_particle_table(particle_lj: &[(f64, f64)]) -> LennardJonesTable {
    let mut types: Vec<(f64, f64)> = Vec::new();
    let mut type_of_atom = Vec::with_capacity(particle_lj.len());
    for &lj in particle_lj {
        let t = match types.iter().position(|&u| u == lj) {
            Some(t) => t,
            None => {
                types.push(lj);
                types.len() - 1
            }
        };
        type_of_atom.push(t as u16);
    }
    let sigma: Vec<f64> = types.iter().map(|t| t.0).collect();
    let epsilon: Vec<f64> = types.iter().map(|t| t.1).collect();
    LennardJonesTable::lorentz_berthelot(type_of_atom, &sigma, &epsilon)
}
