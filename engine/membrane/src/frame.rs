//! Frames: what a pass takes in ([`FrameInput`]: time, positions and box, from this engine's
//! MCAP or from anywhere) and what every observable sees ([`BilayerFrame`]: the same frame
//! with the conventions of [`crate::conventions`] applied once).

use crate::conventions::{
    make_molecules_whole, periodic_centre_of_mass_z, wrap_centred, wrap_positive,
};
use crate::error::AnalysisError;
use crate::system::{BilayerSystem, Leaflet};

/// Positions of every atom of the system, nm, in the structure's atom order.
#[derive(Clone, Copy, Debug)]
pub enum PositionsNm<'a> {
    /// x0, y0, z0, x1, … as `traj::Frame::positions` stores them.
    Flat(&'a [f32]),
    /// One triple per atom, as the MD engine holds them.
    Triples(&'a [[f64; 3]]),
}

impl PositionsNm<'_> {
    fn copy_into(&self, out: &mut Vec<[f64; 3]>) {
        out.clear();
        match self {
            PositionsNm::Flat(p) => out.extend(
                p.chunks_exact(3)
                    .map(|c| [c[0] as f64, c[1] as f64, c[2] as f64]),
            ),
            PositionsNm::Triples(p) => out.extend_from_slice(p),
        }
    }
}

/// One input frame. The box is per frame, so NPT trajectories are analysed with their own
/// boxes; this engine's MCAP frames carry none (its runs are NVT), so the caller passes the
/// structure's CRYST1 box.
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    pub time_ps: f64,
    pub positions_nm: PositionsNm<'a>,
    /// Orthorhombic box edges, nm.
    pub box_nm: [f64; 3],
}

impl<'a> FrameInput<'a> {
    pub fn new(time_ps: f64, positions_nm: &'a [[f64; 3]], box_nm: [f64; 3]) -> Self {
        Self {
            time_ps,
            positions_nm: PositionsNm::Triples(positions_nm),
            box_nm,
        }
    }

    /// A frame of this engine's MCAP trajectories (`traj::stream_frames`), whose time is in ps
    /// and positions in nm.
    pub fn from_traj(frame: &'a traj::Frame, box_nm: [f64; 3]) -> Self {
        Self {
            time_ps: frame.time,
            positions_nm: PositionsNm::Flat(&frame.positions),
            box_nm,
        }
    }
}

/// A frame as the observables see it.
#[derive(Clone, Debug, Default)]
pub struct BilayerFrame {
    /// 0-based position of the frame in the pass.
    pub index: usize,
    pub time_ps: f64,
    pub box_nm: [f64; 3],
    /// The bilayer centre's z in the input frame's coordinates, in [0, L_z): the centre of
    /// mass of the lipid atoms ([`periodic_centre_of_mass_z`]).
    pub centre_z_nm: f64,
    /// The bilayer centre's z in the profiles' frame: 0 in the FS frame; in the SP frame
    /// ([`BilayerSystem::with_substrate_origin`]) its height above the substrate's centre of
    /// mass, so that the silica slab is centred at z = 0 as in the thesis's Fig. 3.4 and its
    /// surface facing the bilayer lies at half the slab's thickness (12.3 Å in the thesis's
    /// SP figures, chapter3.md item 26).
    pub profile_offset_nm: f64,
    /// Every molecule (residue) whole, z measured from the bilayer centre, and each molecule
    /// moved by box vectors so that its first atom has x, y in [0, L) and z in [−L_z/2, L_z/2):
    /// the FS frame, bilayer centre at z = 0.
    pub positions_nm: Vec<[f64; 3]>,
    /// The leaflet of each lipid ([`BilayerSystem::lipids`]) in this frame: upper where the
    /// lipid's headgroup atom has z > 0 (LiPyphilic's `AssignLeaflets` with the midplane at
    /// the centre of mass of the lipids).
    pub leaflets: Vec<Leaflet>,
}

impl BilayerFrame {
    /// The z of an atom from the bilayer centre, wrapped into [−L_z/2, L_z/2): the coordinate
    /// profiles bin by (a molecule's atoms may lie outside the box in `positions_nm`).
    #[inline]
    pub fn z_nm(&self, atom: usize) -> f64 {
        wrap_centred(self.positions_nm[atom][2], self.box_nm[2])
    }

    /// The z of an atom in the profiles' frame: [`BilayerFrame::z_nm`] plus
    /// [`BilayerFrame::profile_offset_nm`], so within [`BilayerFrame::profile_window_nm`].
    #[inline]
    pub fn profile_z_nm(&self, atom: usize) -> f64 {
        self.z_nm(atom) + self.profile_offset_nm
    }

    /// The window of z the box spans in the profiles' frame: its height centred on the
    /// bilayer centre, as in the FS frame (for the thesis's SP14 box, 122 Å with the bilayer
    /// centre 44.5 Å above the silica's, about [−16.5, 105.5) Å).
    pub fn profile_window_nm(&self) -> (f64, f64) {
        let half = 0.5 * self.box_nm[2];
        (self.profile_offset_nm - half, self.profile_offset_nm + half)
    }

    /// The lateral area L_x · L_y.
    pub fn area_nm2(&self) -> f64 {
        self.box_nm[0] * self.box_nm[1]
    }

    pub fn volume_nm3(&self) -> f64 {
        self.area_nm2() * self.box_nm[2]
    }

    /// Fills this frame from `input`, applying the conventions.
    pub(crate) fn fill(
        &mut self,
        system: &BilayerSystem,
        input: &FrameInput<'_>,
        index: usize,
    ) -> Result<(), AnalysisError> {
        let frame_error = |reason: String| AnalysisError::Frame { index, reason };
        let n = system.n_atoms();
        let (given, needed, what) = match input.positions_nm {
            PositionsNm::Flat(p) => (p.len(), 3 * n, "coordinates"),
            PositionsNm::Triples(p) => (p.len(), n, "positions"),
        };
        if given != needed {
            return Err(frame_error(format!(
                "has {given} {what}; the structure's {n} atoms need {needed}"
            )));
        }
        if !input.box_nm.iter().all(|&l| l.is_finite() && l > 0.0) {
            return Err(frame_error(format!(
                "box {:?} nm: every edge must be positive and finite",
                input.box_nm
            )));
        }
        if !input.time_ps.is_finite() {
            return Err(frame_error(format!(
                "time {} ps is not finite",
                input.time_ps
            )));
        }
        input.positions_nm.copy_into(&mut self.positions_nm);
        if let Some(atom) = self
            .positions_nm
            .iter()
            .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(frame_error(format!(
                "atom {atom} has a position that is not finite"
            )));
        }
        let box_nm = input.box_nm;
        self.index = index;
        self.time_ps = input.time_ps;
        self.box_nm = box_nm;
        make_molecules_whole(&mut self.positions_nm, system.molecules(), box_nm);
        self.centre_z_nm = periodic_centre_of_mass_z(
            &self.positions_nm,
            system.lipid_atoms(),
            system.masses_amu(),
            box_nm[2],
        );
        for molecule in system.molecules() {
            let first = self.positions_nm[molecule.start];
            let shift = [
                wrap_positive(first[0], box_nm[0]) - first[0],
                wrap_positive(first[1], box_nm[1]) - first[1],
                wrap_centred(first[2] - self.centre_z_nm, box_nm[2]) - first[2],
            ];
            for p in &mut self.positions_nm[molecule.clone()] {
                for (x, s) in p.iter_mut().zip(shift) {
                    *x += s;
                }
            }
        }
        self.profile_offset_nm = system.substrate_atoms().map_or(0.0, |substrate| {
            let centre = periodic_centre_of_mass_z(
                &self.positions_nm,
                substrate,
                system.masses_amu(),
                box_nm[2],
            );
            -wrap_centred(centre, box_nm[2])
        });
        let positions = &self.positions_nm;
        self.leaflets.clear();
        self.leaflets.extend(system.lipids().iter().map(|lipid| {
            if wrap_centred(positions[lipid.headgroup_atom][2], box_nm[2]) > 0.0 {
                Leaflet::Upper
            } else {
                Leaflet::Lower
            }
        }));
        Ok(())
    }
}
