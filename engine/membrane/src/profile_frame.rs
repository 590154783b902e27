//! The frame the profiles are measured in, and where the bilayer sits in it.
//!
//! - **FS**: z from the bilayer centre (the lipids' centre of mass), as the thesis plots the
//!   free-standing bilayer (Fig. 3.3).
//! - **SP**: z from the centre of mass of the substrate (a supported bilayer's silica), as the
//!   thesis plots the supported ones: its Fig. 3.4 centres the silica at z = 0 and its SP
//!   figures put the silica surface at 12.3 Å, half its slab's thickness, with the bilayer
//!   centre at 44.5 Å (SP14) and 40 Å (SP9) (chapter3.md items 26, text near Table 3.8).
//!
//! The bilayer-centred observables (thickness, fluctuations, leaflets, water layers, z′) do
//! not change with the frame; the profiles (density, water dipole, P→N angle) and the
//! leaflets' heights over time do ([`crate::frame::BilayerFrame::profile_z_nm`]).

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::stats::{BlockAverage, BlockEstimate};
use crate::system::BilayerSystem;

/// Where the profiles' z = 0 is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProfileOrigin {
    /// The bilayer centre (the FS frame).
    #[default]
    #[serde(rename = "FS")]
    BilayerCentre,
    /// The substrate's centre of mass (the SP frame).
    #[serde(rename = "SP")]
    SubstrateCentre,
}

impl ProfileOrigin {
    /// What z is measured from, for axis labels.
    pub fn describe(self) -> &'static str {
        match self {
            ProfileOrigin::BilayerCentre => "z from the bilayer centre",
            ProfileOrigin::SubstrateCentre => "z from the silica's centre of mass",
        }
    }
}

/// The bilayer centre's height in the profiles' frame, frame by frame.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BilayerHeight {
    origin: ProfileOrigin,
    heights_nm: BlockAverage,
}

/// The profiles' frame of a pass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileFrame {
    pub origin: ProfileOrigin,
    /// The bilayer centre's z in that frame: 0 in FS; in SP its height above the silica's
    /// centre of mass (the thesis's 44.5 Å for SP14, 40 Å for SP9).
    pub bilayer_centre_z_nm: BlockEstimate,
}

impl Observable for BilayerHeight {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        *self = Self {
            origin: match system.substrate_atoms() {
                Some(_) => ProfileOrigin::SubstrateCentre,
                None => ProfileOrigin::BilayerCentre,
            },
            heights_nm: BlockAverage::default(),
        };
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        self.heights_nm.add(frame.profile_offset_nm);
        Ok(())
    }
}

impl Conclude for BilayerHeight {
    type Output = ProfileFrame;

    fn conclude(&self) -> Result<ProfileFrame, AnalysisError> {
        Ok(ProfileFrame {
            origin: self.origin,
            bilayer_centre_z_nm: self.heights_nm.estimate(),
        })
    }
}
