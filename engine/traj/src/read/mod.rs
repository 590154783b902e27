//! Trajectories written by other engines, read frame by frame: DCD as CHARMM and NAMD write it
//! ([`dcd`]), XTC ([`xtc`], through the `molly` crate) and TRR ([`trr`]) as GROMACS writes them.
//!
//! Every reader hands out the same [`InputFrame`] (time in ps, positions in nm as f32 triples,
//! the orthorhombic box in nm when the file has one), so analyses never see the file's units.
//! Memory is one frame: the readers stream. A file that ends inside a frame is an error naming
//! the frame ([`ReadError`]), never a silently shorter trajectory; [`scan`] reads a whole file
//! once to check it and to report its atoms, frames and times.
//!
//! Only orthorhombic boxes are accepted (the analyses bin along z and use the minimum image of
//! a rectangular box); a triclinic frame is an error naming the frame and its angles.
//!
//! CPD particles with cell labels — LAMMPS text dumps ([`lammps_dump`]) and extended XYZ
//! ([`xyz`]) — have readers of their own ([`cells`]): they need no topology, keep the file's
//! units and give each particle's cell and type.

use std::fmt;
use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::Path;

pub mod cells;
pub mod dcd;
pub mod lammps_dump;
pub mod trr;
pub mod xtc;
pub mod xyz;

/// Bytes of buffered reading per file.
const READ_BUFFER_BYTES: usize = 1 << 20;

/// The file formats of other engines: MD trajectories of a topology's atoms (DCD, XTC, TRR),
/// and CPD particles with cell labels (LAMMPS text dumps, extended XYZ; see [`cells`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Dcd,
    Xtc,
    Trr,
    #[serde(rename = "lammps-dump")]
    LammpsDump,
    Xyz,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Dcd => "dcd",
            Format::Xtc => "xtc",
            Format::Trr => "trr",
            Format::LammpsDump => "lammps-dump",
            Format::Xyz => "xyz",
        }
    }

    pub fn parse(name: &str) -> Option<Format> {
        match name.to_ascii_lowercase().as_str() {
            "dcd" => Some(Format::Dcd),
            "xtc" => Some(Format::Xtc),
            "trr" => Some(Format::Trr),
            "lammps-dump" => Some(Format::LammpsDump),
            "xyz" => Some(Format::Xyz),
            _ => None,
        }
    }

    /// Whether the file holds CPD particles with cell labels (read by [`cells`], no topology)
    /// rather than the atoms of an MD topology (read by [`open`]).
    pub fn holds_cells(self) -> bool {
        matches!(self, Format::LammpsDump | Format::Xyz)
    }
}

/// One frame as every reader gives it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InputFrame {
    /// The integration step the file records (DCD: ISTART + k · NSAVC).
    pub step: i64,
    pub time_ps: f64,
    /// x0, y0, z0, x1, … in nm (a TRR in double precision is rounded to f32).
    pub positions_nm: Vec<f32>,
    /// Orthorhombic box edges in nm; `None` where the file has no box for this frame (a DCD
    /// without unit cell records, or zero edges).
    pub box_nm: Option<[f64; 3]>,
}

/// Why a file could not be read: the 0-based frame where it happened, if inside one.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub frame: Option<usize>,
    pub reason: String,
}

impl ReadError {
    pub fn header(reason: impl Into<String>) -> Self {
        Self {
            frame: None,
            reason: reason.into(),
        }
    }

    pub fn at_frame(frame: usize, reason: impl Into<String>) -> Self {
        Self {
            frame: Some(frame),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.frame {
            Some(k) => write!(f, "frame {k}: {}", self.reason),
            None => write!(f, "header: {}", self.reason),
        }
    }
}

impl std::error::Error for ReadError {}

/// A frame-by-frame reader of one file.
pub trait FrameReader: Send {
    /// Atoms per frame, from the file's header.
    fn n_atoms(&self) -> usize;
    /// Reads the next frame into `frame`; `Ok(false)` at the end of the file.
    fn read_next(&mut self, frame: &mut InputFrame) -> Result<bool, ReadError>;
}

/// Opens `path` as a `format` file, reading its header.
pub fn open(path: &Path, format: Format) -> Result<Box<dyn FrameReader>, ReadError> {
    let file = File::open(path).map_err(|e| ReadError::header(format!("cannot open: {e}")))?;
    let length = file
        .metadata()
        .map_err(|e| ReadError::header(format!("cannot read its size: {e}")))?
        .len();
    let source = BufReader::with_capacity(READ_BUFFER_BYTES, file);
    Ok(match format {
        Format::Dcd => Box::new(dcd::DcdReader::new(source)?),
        Format::Xtc => Box::new(xtc::XtcReader::new(source, length)?),
        Format::Trr => Box::new(trr::TrrReader::new(source)?),
        Format::LammpsDump | Format::Xyz => {
            return Err(ReadError::header(format!(
                "{} holds CPD particles with cell labels, not the atoms of an MD topology",
                format.name()
            )));
        }
    })
}

/// What [`scan`] found in a whole file.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    pub n_atoms: usize,
    pub frames: usize,
    pub first_time_ps: f64,
    pub last_time_ps: f64,
    /// Every frame has a box.
    pub has_box: bool,
}

/// Reads every frame of `path` once: the atom count, the frame count and times, and whether
/// every frame has a box. Fails naming the first frame that cannot be read, that has another
/// atom count, a time that is not finite or a triclinic box; an empty file fails.
pub fn scan(path: &Path, format: Format) -> Result<Summary, ReadError> {
    let mut reader = open(path, format)?;
    let mut frame = InputFrame::default();
    let mut summary = Summary {
        n_atoms: reader.n_atoms(),
        frames: 0,
        first_time_ps: 0.0,
        last_time_ps: 0.0,
        has_box: true,
    };
    while reader.read_next(&mut frame)? {
        if !frame.time_ps.is_finite() {
            return Err(ReadError::at_frame(
                summary.frames,
                format!("time {} is not a number", frame.time_ps),
            ));
        }
        if summary.frames == 0 {
            summary.first_time_ps = frame.time_ps;
        }
        summary.last_time_ps = frame.time_ps;
        summary.has_box &= frame.box_nm.is_some();
        summary.frames += 1;
    }
    if summary.frames == 0 {
        return Err(ReadError::header("the file holds no frame"));
    }
    Ok(summary)
}

/// The orthorhombic box of edges `edges_nm`, or an error naming the non-right angles (degrees);
/// `None` when every edge is zero (files write zeros for "no box").
pub(crate) fn orthorhombic_box(
    frame: usize,
    edges_nm: [f64; 3],
    angles_deg: [f64; 3],
) -> Result<Option<[f64; 3]>, ReadError> {
    const RIGHT_ANGLE_TOLERANCE_DEG: f64 = 1e-3;
    if edges_nm.iter().all(|&e| e == 0.0) {
        return Ok(None);
    }
    if edges_nm.iter().any(|e| !e.is_finite() || *e <= 0.0) {
        return Err(ReadError::at_frame(
            frame,
            format!("box edges {edges_nm:?} nm are not positive numbers"),
        ));
    }
    if angles_deg
        .iter()
        .any(|a| (a - 90.0).abs() > RIGHT_ANGLE_TOLERANCE_DEG)
    {
        return Err(ReadError::at_frame(
            frame,
            format!(
                "the box is triclinic (angles α, β, γ = {angles_deg:?}°); only orthorhombic boxes are analysed"
            ),
        ));
    }
    Ok(Some(edges_nm))
}

/// The orthorhombic box of GROMACS box vectors `a`, `b`, `c` (nm), as [`orthorhombic_box`].
pub(crate) fn box_from_vectors(
    frame: usize,
    a: [f64; 3],
    b: [f64; 3],
    c: [f64; 3],
) -> Result<Option<[f64; 3]>, ReadError> {
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let angle = |u: [f64; 3], v: [f64; 3]| {
        let (nu, nv) = (norm(u), norm(v));
        if nu == 0.0 || nv == 0.0 {
            90.0
        } else {
            ((u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (nu * nv))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        }
    };
    // A box with right angles but rotated off the axes would still mislead a z profile.
    let rotated = [a[1], a[2], b[0], b[2], c[0], c[1]]
        .iter()
        .any(|&v| v != 0.0)
        && [angle(b, c), angle(a, c), angle(a, b)]
            .iter()
            .all(|x| (x - 90.0).abs() < 1e-3);
    if rotated {
        return Err(ReadError::at_frame(
            frame,
            format!("the box vectors {a:?}, {b:?}, {c:?} nm are not along x, y and z"),
        ));
    }
    orthorhombic_box(
        frame,
        [norm(a), norm(b), norm(c)],
        [angle(b, c), angle(a, c), angle(a, b)],
    )
}

/// Reads exactly `buffer.len()` bytes; `Ok(false)` when the source was already at its end, an
/// error when it ends part way (`what` names the part for the message).
pub(crate) fn read_or_end(
    source: &mut impl Read,
    buffer: &mut [u8],
    frame: usize,
    what: &str,
) -> Result<bool, ReadError> {
    let mut filled = 0;
    while filled < buffer.len() {
        match source.read(&mut buffer[filled..]) {
            Ok(0) if filled == 0 => return Ok(false),
            Ok(0) => {
                return Err(ReadError::at_frame(
                    frame,
                    format!(
                        "the file ends inside the {what} ({filled} of {} bytes): it is truncated",
                        buffer.len()
                    ),
                ));
            }
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ReadError::at_frame(frame, format!("read error: {e}"))),
        }
    }
    Ok(true)
}

/// As [`read_or_end`], where the end of the file is an error too.
pub(crate) fn read_exact(
    source: &mut impl Read,
    buffer: &mut [u8],
    frame: usize,
    what: &str,
) -> Result<(), ReadError> {
    if read_or_end(source, buffer, frame, what)? || buffer.is_empty() {
        Ok(())
    } else {
        Err(ReadError::at_frame(
            frame,
            format!(
                "the file ends before the {what} ({} bytes): it is truncated",
                buffer.len()
            ),
        ))
    }
}
