//! Frames of CPD particles as other engines write them: each particle with its id, its cell
//! (LAMMPS's molecule) and, where the file has one, a type that says which aggregate it belongs
//! to — LAMMPS text dumps ([`super::lammps_dump`]) and extended XYZ with a cell column
//! ([`super::xyz`]).
//!
//! Unlike the MD readers ([`super::InputFrame`]: nm, ps, f32) these keep the file's own units
//! (σ and T for CPD), its step numbers and its box with the periodic flags, in f64: the shape
//! analysis wants every printed digit. Particles come sorted by id whatever order the file
//! writes them in. Memory is one frame; a file that ends inside a frame is an error naming the
//! frame and the line, never a shorter trajectory.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use super::{Format, READ_BUFFER_BYTES, ReadError};

/// The box of a frame: its bounds on each axis and which axes are periodic.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoxBounds {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub periodic: [bool; 3],
}

impl BoxBounds {
    /// hi − lo on each axis.
    pub fn lengths(&self) -> [f64; 3] {
        std::array::from_fn(|axis| self.hi[axis] - self.lo[axis])
    }
}

/// One frame of particles with cell labels, sorted by particle id.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellFrame {
    /// The step the file records (LAMMPS `ITEM: TIMESTEP`; XYZ `step=`, else the frame index).
    pub step: i64,
    /// The time the file records, in its own units (LAMMPS `ITEM: TIME`, XYZ `Time=`).
    pub time: Option<f64>,
    /// Particle ids, ascending.
    pub ids: Vec<u64>,
    /// The cell (molecule) of each particle.
    pub cells: Vec<u64>,
    /// The type of each particle, where the file has a type column.
    pub types: Option<Vec<u64>>,
    /// Positions in the file's length unit (scaled coordinates converted with the box).
    pub positions: Vec<[f64; 3]>,
    /// The box, where the file has one (a LAMMPS dump always; XYZ with `Lattice=`).
    pub bounds: Option<BoxBounds>,
}

/// A frame-by-frame reader of particles with cell labels.
pub trait CellFrameReader: Send {
    /// Reads the next frame into `frame`; `Ok(false)` at the end of the file.
    fn read_next(&mut self, frame: &mut CellFrame) -> Result<bool, ReadError>;
}

/// Opens `path` as a `format` file of particles with cell labels (`lammps-dump` or `xyz`).
pub fn open(path: &Path, format: Format) -> Result<Box<dyn CellFrameReader>, ReadError> {
    let file = File::open(path).map_err(|e| ReadError::header(format!("cannot open: {e}")))?;
    let source = BufReader::with_capacity(READ_BUFFER_BYTES, file);
    match format {
        Format::LammpsDump => Ok(Box::new(super::lammps_dump::LammpsDumpReader::new(source))),
        Format::Xyz => Ok(Box::new(super::xyz::XyzReader::new(source))),
        Format::Dcd | Format::Xtc | Format::Trr => Err(ReadError::header(format!(
            "{} holds atoms of an MD topology, not particles with cell labels",
            format.name()
        ))),
    }
}

/// What [`scan`] found in a whole file.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CellSummary {
    pub particles: usize,
    /// Distinct cells (molecules).
    pub cells: usize,
    pub frames: usize,
    pub first_step: i64,
    pub last_step: i64,
    /// The particles carry a type column.
    pub has_types: bool,
    /// The first frame's box, if it has one.
    pub bounds: Option<BoxBounds>,
}

/// Reads every frame of `path` once. Fails naming the first frame that cannot be read, that
/// holds other particles (ids) or other cells than the first, whose step does not follow the
/// previous one's, or that has a box where the first had none (or none where it had one); an
/// empty file fails.
pub fn scan(path: &Path, format: Format) -> Result<CellSummary, ReadError> {
    let mut reader = open(path, format)?;
    let mut first = CellFrame::default();
    if !reader.read_next(&mut first)? {
        return Err(ReadError::header("the file holds no frame"));
    }
    let mut cells = first.cells.clone();
    cells.sort_unstable();
    cells.dedup();
    let mut summary = CellSummary {
        particles: first.ids.len(),
        cells: cells.len(),
        frames: 1,
        first_step: first.step,
        last_step: first.step,
        has_types: first.types.is_some(),
        bounds: first.bounds,
    };
    let mut frame = CellFrame::default();
    while reader.read_next(&mut frame)? {
        let k = summary.frames;
        check_same_particles(k, &first, &frame)?;
        if frame.step <= summary.last_step {
            return Err(ReadError::at_frame(
                k,
                format!(
                    "step {} does not follow the previous frame's step {} (a restarted run \
                     repeats frames: keep one of each)",
                    frame.step, summary.last_step
                ),
            ));
        }
        summary.last_step = frame.step;
        summary.frames += 1;
    }
    Ok(summary)
}

/// Frame `k` holds the particles of `first`, in the same cells, with a type column and a box
/// where the first has them.
pub fn check_same_particles(
    k: usize,
    first: &CellFrame,
    frame: &CellFrame,
) -> Result<(), ReadError> {
    if frame.ids.len() != first.ids.len() {
        return Err(ReadError::at_frame(
            k,
            format!(
                "{} particles where frame 0 has {}",
                frame.ids.len(),
                first.ids.len()
            ),
        ));
    }
    if let Some(i) = (0..frame.ids.len()).find(|&i| frame.ids[i] != first.ids[i]) {
        return Err(ReadError::at_frame(
            k,
            format!(
                "particle id {} where frame 0 has id {} (the frames hold other particles)",
                frame.ids[i], first.ids[i]
            ),
        ));
    }
    if let Some(i) = (0..frame.ids.len()).find(|&i| frame.cells[i] != first.cells[i]) {
        return Err(ReadError::at_frame(
            k,
            format!(
                "particle {} is in cell {} where frame 0 has it in cell {}",
                frame.ids[i], frame.cells[i], first.cells[i]
            ),
        ));
    }
    if frame.types.is_some() != first.types.is_some() {
        return Err(ReadError::at_frame(
            k,
            "the type column comes and goes between frames",
        ));
    }
    if frame.bounds.is_some() != first.bounds.is_some() {
        return Err(ReadError::at_frame(
            k,
            "the box comes and goes between frames",
        ));
    }
    Ok(())
}

/// One particle's record as a file line gives it, before sorting by id.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ParticleRecord {
    pub id: u64,
    pub cell: u64,
    pub kind: Option<u64>,
    pub position: [f64; 3],
}

/// Fills `frame`'s particle columns from `records`, sorted by id; duplicate ids are an error
/// naming them.
pub(crate) fn fill_sorted(
    frame_index: usize,
    records: &mut [ParticleRecord],
    frame: &mut CellFrame,
) -> Result<(), ReadError> {
    records.sort_unstable_by_key(|r| r.id);
    if let Some(pair) = records.windows(2).find(|w| w[0].id == w[1].id) {
        return Err(ReadError::at_frame(
            frame_index,
            format!("particle id {} appears twice", pair[0].id),
        ));
    }
    frame.ids.clear();
    frame.cells.clear();
    frame.positions.clear();
    frame.ids.extend(records.iter().map(|r| r.id));
    frame.cells.extend(records.iter().map(|r| r.cell));
    frame.positions.extend(records.iter().map(|r| r.position));
    let typed = records.first().is_some_and(|r| r.kind.is_some());
    frame.types = typed.then(|| records.iter().map(|r| r.kind.unwrap_or_default()).collect());
    Ok(())
}

/// Lines of a text trajectory with their 1-based numbers, for messages.
pub(crate) struct Lines<R: BufRead> {
    source: R,
    buffer: String,
    /// The number of the line last read (0 before the first).
    pub number: usize,
    /// The line last read ends the file without a line ending: perhaps cut.
    unterminated: bool,
}

impl<R: BufRead> Lines<R> {
    pub fn new(source: R) -> Self {
        Self {
            source,
            buffer: String::new(),
            number: 0,
            unterminated: false,
        }
    }

    /// The next line without its line ending, with its number; `None` at the end of the file.
    pub fn next_line(&mut self, frame: usize) -> Result<Option<(usize, &str)>, ReadError> {
        self.buffer.clear();
        let read = self.source.read_line(&mut self.buffer).map_err(|e| {
            let why = if e.kind() == std::io::ErrorKind::InvalidData {
                "not UTF-8 text (a binary file?)".to_string()
            } else {
                e.to_string()
            };
            line_error(frame, self.number + 1, why)
        })?;
        if read == 0 {
            return Ok(None);
        }
        self.number += 1;
        self.unterminated = !self.buffer.ends_with('\n');
        Ok(Some((
            self.number,
            self.buffer.trim_end_matches(['\n', '\r']),
        )))
    }

    /// The next line and its number; the end of the file is an error: the frame is truncated
    /// where it expected `what`.
    pub fn require(&mut self, frame: usize, what: &str) -> Result<(usize, &str), ReadError> {
        let last = self.number;
        self.next_line(frame)?.ok_or_else(|| {
            ReadError::at_frame(
                frame,
                format!(
                    "the file ends after line {last}, inside the frame (where {what} should \
                     follow): it is truncated"
                ),
            )
        })
    }
}

impl<R: BufRead> Lines<R> {
    /// The error `why` at line `line` (the last read) of frame `frame`: a cut file when the
    /// line ends the file without a line ending.
    pub fn bad_line(&self, frame: usize, line: usize, why: String) -> ReadError {
        if self.unterminated {
            line_error(
                frame,
                line,
                format!("the file ends inside this line ({why}): it is truncated"),
            )
        } else {
            line_error(frame, line, why)
        }
    }
}

/// An error at line `line` of frame `frame`.
pub(crate) fn line_error(frame: usize, line: usize, why: impl std::fmt::Display) -> ReadError {
    ReadError::at_frame(frame, format!("line {line}: {why}"))
}

/// A finite number from `text`, or why not (`what` names it).
pub(crate) fn parse_number(text: &str, what: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{what} = {v} is not a finite number")),
        Err(_) => Err(format!("{what} = {text:?} is not a number")),
    }
}

/// A non-negative integer label from `text`, or why not.
pub(crate) fn parse_label(text: &str, what: &str) -> Result<u64, String> {
    text.parse::<u64>()
        .map_err(|_| format!("{what} = {text:?} is not a non-negative integer"))
}

/// What a column of a text trajectory (LAMMPS dump, extended XYZ) holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Role {
    Id,
    Cell,
    Type,
    Axis(usize),
    Skipped,
}
