//! Acyl-chain order parameter S_CD per carbon (thesis Eq. 3.4, Fig. 3.10).
//!
//! S_CD^i = ½ ⟨3 cos²θ − 1⟩ (Eq. 3.4), θ the angle between a C_i–H bond of carbon i and the
//! bilayer normal z; the average runs over both (three, on the terminal methyl) hydrogens of
//! carbon i, every lipid of both leaflets and every frame, as LiPyphilic's `SCC` and
//! MDAnalysis-based tools average it. cos²θ does not depend on the bond's direction, so no
//! per-leaflet sign enters. Bond vectors come from whole molecules ([`crate::frame`]).
//!
//! Sign: fluid-phase tails have S_CD < 0 (bonds more perpendicular than parallel to the
//! normal); the field plots −S_CD, and so does the result's `minus_s_cd`. S_CD = −½ for a C–H
//! bond perpendicular to z, 1 for one along z. The thesis states neither its chain(s) nor its
//! sign (chapter3.md O4): both chains are reported, sn-1 and sn-2 separately, with carbons
//! numbered from the carbonyl (C2 the first with hydrogens, C14 the terminal methyl of DMPC).
//!
//! CHARMM36 names: sn-1 is the C3x chain (C32 … C314, hydrogens HnX, HnY and H14Z), sn-2 the
//! C2x chain (C22 … C214, hydrogens HnR, HnS and H14T). Every spelling of
//! [`crate::groups::name_spellings`] is accepted (`0C21` for `C210` in the vendored FS PDB).

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::groups::name_spellings;
use crate::stats::BlockAverage;
use crate::system::{BilayerSystem, Leaflet};

/// One acyl chain by its atom names: carbon n is `C{chain_digit}{n}`, its hydrogens
/// `H{n}{letter}` for the letters present.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AcylChain {
    /// "sn-1", "sn-2".
    pub name: String,
    pub chain_digit: char,
    pub hydrogen_letters: Vec<char>,
    pub first_carbon: u32,
    pub last_carbon: u32,
}

impl AcylChain {
    /// CHARMM36 sn-1 (the C3x chain), carbons 2 to `last_carbon` (14 for DMPC).
    pub fn charmm36_sn1(last_carbon: u32) -> Self {
        Self {
            name: "sn-1".into(),
            chain_digit: '3',
            hydrogen_letters: vec!['X', 'Y', 'Z'],
            first_carbon: 2,
            last_carbon,
        }
    }

    /// CHARMM36 sn-2 (the C2x chain), carbons 2 to `last_carbon` (14 for DMPC).
    pub fn charmm36_sn2(last_carbon: u32) -> Self {
        Self {
            name: "sn-2".into(),
            chain_digit: '2',
            hydrogen_letters: vec!['R', 'S', 'T'],
            first_carbon: 2,
            last_carbon,
        }
    }

    fn carbon_name(&self, n: u32) -> String {
        format!("C{}{n}", self.chain_digit)
    }
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Bond {
    /// Index of the carbon in the chain (0 for `first_carbon`).
    carbon: usize,
    lipid: usize,
    c: usize,
    h: usize,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Sums {
    sum: f64,
    count: u64,
}

impl Sums {
    fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct ChainState {
    bonds: Vec<Bond>,
    hydrogens_per_lipid: Vec<usize>,
    /// Per carbon: [upper, lower].
    sums: Vec<[Sums; 2]>,
    /// Per carbon: the per-frame mean over both leaflets.
    blocks: Vec<BlockAverage>,
}

/// S_CD of every carbon of the given chains.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OrderParameter {
    chains: Vec<AcylChain>,
    state: Vec<ChainState>,
    frames: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarbonOrder {
    /// Carbon number along the chain (2 … 14 for DMPC).
    pub carbon: u32,
    pub carbon_name: String,
    pub hydrogens_per_lipid: usize,
    /// S_CD over both leaflets, all frames (Eq. 3.4).
    pub s_cd: f64,
    /// −S_CD, as order-parameter plots show it.
    pub minus_s_cd: f64,
    /// Block-averaged standard error of `s_cd` over frames; `None` for short runs.
    pub standard_error: Option<f64>,
    pub standard_error_converged: bool,
    /// S_CD of each leaflet; `None` for a leaflet without lipids.
    pub upper_s_cd: Option<f64>,
    pub lower_s_cd: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChainOrder {
    pub chain: String,
    pub carbons: Vec<CarbonOrder>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderParameters {
    pub chains: Vec<ChainOrder>,
    pub frames: usize,
}

impl OrderParameter {
    pub fn new(chains: Vec<AcylChain>) -> Self {
        Self {
            chains,
            state: Vec::new(),
            frames: 0,
        }
    }

    /// Both chains of CHARMM36 DMPC, carbons 2–14.
    pub fn dmpc() -> Self {
        Self::new(vec![
            AcylChain::charmm36_sn1(14),
            AcylChain::charmm36_sn2(14),
        ])
    }
}

/// The atom among `atoms` with any spelling of `name`.
fn find_atom(system: &BilayerSystem, atoms: std::ops::Range<usize>, name: &str) -> Option<usize> {
    let spellings = name_spellings(name);
    atoms.into_iter().find(|&a| {
        spellings
            .iter()
            .any(|s| *s == system.structure().atoms[a].name)
    })
}

impl Observable for OrderParameter {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        let mut state = Vec::with_capacity(self.chains.len());
        for chain in &self.chains {
            if chain.first_carbon > chain.last_carbon {
                return Err(AnalysisError::Parameter(format!(
                    "chain {}: first carbon {} is after the last {}",
                    chain.name, chain.first_carbon, chain.last_carbon
                )));
            }
            let carbons = (chain.last_carbon - chain.first_carbon + 1) as usize;
            let mut bonds = Vec::new();
            let mut hydrogens_per_lipid = vec![0; carbons];
            for (l, lipid) in system.lipids().iter().enumerate() {
                let residue = &system.structure().residues[lipid.residue];
                for (k, n) in (chain.first_carbon..=chain.last_carbon).enumerate() {
                    let carbon_name = chain.carbon_name(n);
                    let c =
                        find_atom(system, lipid.atoms.clone(), &carbon_name).ok_or_else(|| {
                            AnalysisError::Topology(format!(
                                "{} chain: lipid {} {} has no atom {carbon_name}",
                                chain.name, residue.name, residue.number
                            ))
                        })?;
                    let hydrogens: Vec<usize> = chain
                        .hydrogen_letters
                        .iter()
                        .filter_map(|letter| {
                            find_atom(system, lipid.atoms.clone(), &format!("H{n}{letter}"))
                        })
                        .collect();
                    if hydrogens.is_empty() {
                        return Err(AnalysisError::Topology(format!(
                            "{} chain: lipid {} {} has no hydrogen H{n}{:?} on {carbon_name}",
                            chain.name, residue.name, residue.number, chain.hydrogen_letters
                        )));
                    }
                    if l == 0 {
                        hydrogens_per_lipid[k] = hydrogens.len();
                    }
                    bonds.extend(hydrogens.into_iter().map(|h| Bond {
                        carbon: k,
                        lipid: l,
                        c,
                        h,
                    }));
                }
            }
            state.push(ChainState {
                bonds,
                hydrogens_per_lipid,
                sums: vec![[Sums::default(); 2]; carbons],
                blocks: vec![BlockAverage::default(); carbons],
            });
        }
        self.state = state;
        self.frames = 0;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let p = &frame.positions_nm;
        for chain in &mut self.state {
            let mut this_frame = vec![Sums::default(); chain.sums.len()];
            for bond in &chain.bonds {
                let v = [
                    p[bond.h][0] - p[bond.c][0],
                    p[bond.h][1] - p[bond.c][1],
                    p[bond.h][2] - p[bond.c][2],
                ];
                let cos2 = v[2] * v[2] / (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
                let s = 1.5 * cos2 - 0.5;
                let side = match frame.leaflets[bond.lipid] {
                    Leaflet::Upper => 0,
                    Leaflet::Lower => 1,
                };
                let sums = &mut chain.sums[bond.carbon][side];
                sums.sum += s;
                sums.count += 1;
                this_frame[bond.carbon].sum += s;
                this_frame[bond.carbon].count += 1;
            }
            for (blocks, sums) in chain.blocks.iter_mut().zip(&this_frame) {
                blocks.add(sums.mean().unwrap_or(0.0));
            }
        }
        self.frames += 1;
        Ok(())
    }
}

impl Conclude for OrderParameter {
    type Output = OrderParameters;

    fn conclude(&self) -> Result<OrderParameters, AnalysisError> {
        if self.frames == 0 {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        }
        let chains = self
            .chains
            .iter()
            .zip(&self.state)
            .map(|(chain, state)| ChainOrder {
                chain: chain.name.clone(),
                carbons: (chain.first_carbon..=chain.last_carbon)
                    .enumerate()
                    .map(|(k, n)| {
                        let [upper, lower] = state.sums[k];
                        let both = Sums {
                            sum: upper.sum + lower.sum,
                            count: upper.count + lower.count,
                        };
                        let s_cd = both.mean().unwrap_or(0.0);
                        let blocks = state.blocks[k].estimate();
                        CarbonOrder {
                            carbon: n,
                            carbon_name: chain.carbon_name(n),
                            hydrogens_per_lipid: state.hydrogens_per_lipid[k],
                            s_cd,
                            minus_s_cd: -s_cd,
                            standard_error: blocks.standard_error,
                            standard_error_converged: blocks.converged,
                            upper_s_cd: upper.mean(),
                            lower_s_cd: lower.mean(),
                        }
                    })
                    .collect(),
            })
            .collect();
        Ok(OrderParameters {
            chains,
            frames: self.frames,
        })
    }
}
