//! CHARMM/NAMD DCD trajectories, as VMD, MDAnalysis, MDTraj and CHARMM-GUI tools read them.
//!
//! The file is a sequence of little-endian Fortran unformatted records (each a 4-byte length, the
//! payload, the length again):
//!
//! | record | payload |
//! |---|---|
//! | header, 84 bytes | `CORD`, then ICNTRL[20] as i32 (below) |
//! | title | NTITLE (i32), then NTITLE lines of 80 ASCII characters (`REMARKS …`) |
//! | atoms, 4 bytes | N (i32) |
//! | per frame: unit cell, 48 bytes | A, cos γ, B, cos β, cos α, C as f64 (Å) |
//! | per frame: X, Y, Z, 4N bytes each | coordinates as f32, Å |
//!
//! ICNTRL: [0] NSET frames, [1] ISTART the step of the first frame, [2] NSAVC steps between
//! frames, [3] NSTEP the step of the last frame, [8] NAMNF = 0 fixed atoms, [9] DELTA the
//! integration time step as an f32 in AKMA time units (1 AKMA = 48.88821 fs, CHARMM's TIMFAC),
//! [10] = 1 a unit cell record precedes every frame, [19] = 24 the CHARMM version (a nonzero
//! version is what marks the CHARMM flavour, with its f32 DELTA and unit cell, to readers).
//! Readers take the time of frame k as (ISTART + k · NSAVC) · DELTA.
//!
//! The unit cell record is CHARMM's and NAMD's (since 2.5): edge lengths with the cosines of
//! the angles in the order A, cos γ (a∧b), B, cos β (a∧c), cos α (b∧c), C. VMD's dcdplugin and
//! MDAnalysis both recognise cosines (all three in [−1, 1]) and give 90° for the zeros an
//! orthorhombic box writes. Only orthorhombic boxes are written, the only ones the MD engine has.
//!
//! NSET and NSTEP are patched in the header after every frame, so a file cut short by a crash or
//! a cancelled job is still a valid trajectory of the frames written so far; [`DcdWriter::finish`]
//! flushes and hands the sink back.

use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom, Write};

/// ps per AKMA time unit (CHARMM's TIMFAC 0.0488882 ps; MDAnalysis uses 4.888821e-14 s).
pub const PS_PER_AKMA: f64 = 0.048_888_21;
/// Å per nm.
const ANGSTROM_PER_NM: f64 = 10.0;
/// CHARMM version written into ICNTRL[19].
const CHARMM_VERSION: i32 = 24;
/// Byte offsets of ICNTRL[0] (NSET) and ICNTRL[3] (NSTEP) in the file.
const NSET_OFFSET: u64 = 8;
const NSTEP_OFFSET: u64 = 20;

/// Writes a DCD file frame by frame; see the module documentation for the layout.
pub struct DcdWriter<W: Write + Seek> {
    sink: W,
    n_atoms: usize,
    first_step: i32,
    save_interval_steps: i32,
    frames: i32,
    /// Reused per-axis f32 buffers and the byte buffer of one coordinate record.
    axis: Vec<f32>,
    bytes: Vec<u8>,
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

fn record(sink: &mut impl Write, payload: &[u8]) -> io::Result<()> {
    let length = u32::try_from(payload.len())
        .ok()
        .filter(|&l| l <= i32::MAX as u32)
        .ok_or_else(|| {
            invalid(format!(
                "DCD record of {} bytes exceeds the 32-bit record marker",
                payload.len()
            ))
        })?;
    sink.write_all(&length.to_le_bytes())?;
    sink.write_all(payload)?;
    sink.write_all(&length.to_le_bytes())
}

/// An 80-character title line, padded with spaces, non-ASCII replaced by '?'.
fn title_line(text: &str) -> [u8; 80] {
    let mut line = [b' '; 80];
    for (slot, c) in line.iter_mut().zip(text.chars()) {
        *slot = if c.is_ascii() && !c.is_ascii_control() {
            c as u8
        } else {
            b'?'
        };
    }
    line
}

impl<W: Write + Seek> DcdWriter<W> {
    /// Starts a DCD file at the sink's current position (normally its start: the header is
    /// patched at absolute offsets) with two default title lines. `timestep_ps` is the
    /// integration time step, `save_interval_steps` the steps between frames and `first_step` the
    /// step number of the first frame, so frame k is at step `first_step + k ·
    /// save_interval_steps` and time (that step) × `timestep_ps`.
    pub fn new(
        sink: W,
        n_atoms: usize,
        timestep_ps: f64,
        save_interval_steps: u64,
        first_step: u64,
    ) -> io::Result<Self> {
        let remarks = [
            "REMARKS cpdmd DCD: positions in Angstrom, unit cell A cos(g) B cos(b) cos(a) C"
                .to_string(),
            format!(
                "REMARKS timestep {timestep_ps} ps, a frame every {save_interval_steps} steps from step {first_step}"
            ),
        ];
        Self::with_remarks(
            sink,
            n_atoms,
            timestep_ps,
            save_interval_steps,
            first_step,
            &remarks,
        )
    }

    /// As [`DcdWriter::new`] with the given title lines (each cut or padded to 80 characters;
    /// CHARMM convention starts them with "REMARKS").
    pub fn with_remarks(
        mut sink: W,
        n_atoms: usize,
        timestep_ps: f64,
        save_interval_steps: u64,
        first_step: u64,
        remarks: &[String],
    ) -> io::Result<Self> {
        let n = i32::try_from(n_atoms)
            .ok()
            .filter(|&n| n > 0 && n_atoms * 4 <= i32::MAX as usize)
            .ok_or_else(|| invalid(format!("DCD: cannot store {n_atoms} atoms")))?;
        let first = i32::try_from(first_step)
            .map_err(|_| invalid(format!("DCD: first step {first_step} exceeds 32 bits")))?;
        let interval = i32::try_from(save_interval_steps)
            .ok()
            .filter(|&i| i > 0)
            .ok_or_else(|| {
                invalid(format!(
                    "DCD: save interval of {save_interval_steps} steps must be ≥ 1 and fit 32 bits"
                ))
            })?;
        if !(timestep_ps.is_finite() && timestep_ps > 0.0) {
            return Err(invalid(format!(
                "DCD: time step {timestep_ps} ps must be positive"
            )));
        }
        if sink.stream_position()? != 0 {
            return Err(invalid(
                "DCD: the sink must be at its start (the header is patched in place)".into(),
            ));
        }

        let mut header = Vec::with_capacity(84);
        header.extend_from_slice(b"CORD");
        let mut icntrl = [0i32; 20];
        icntrl[0] = 0; // NSET, patched per frame
        icntrl[1] = first; // ISTART
        icntrl[2] = interval; // NSAVC
        icntrl[3] = 0; // NSTEP, patched per frame
        icntrl[8] = 0; // NAMNF: no fixed atoms
        icntrl[10] = 1; // a unit cell record in every frame
        icntrl[19] = CHARMM_VERSION;
        for (k, value) in icntrl.iter().enumerate() {
            if k == 9 {
                let delta_akma = (timestep_ps / PS_PER_AKMA) as f32;
                header.extend_from_slice(&delta_akma.to_le_bytes());
            } else {
                header.extend_from_slice(&value.to_le_bytes());
            }
        }
        record(&mut sink, &header)?;

        let lines = if remarks.is_empty() {
            vec![title_line("REMARKS cpdmd")]
        } else {
            remarks.iter().map(|r| title_line(r)).collect()
        };
        let mut title = Vec::with_capacity(4 + 80 * lines.len());
        title.extend_from_slice(&(lines.len() as i32).to_le_bytes());
        for line in &lines {
            title.extend_from_slice(line);
        }
        record(&mut sink, &title)?;
        record(&mut sink, &n.to_le_bytes())?;

        Ok(DcdWriter {
            sink,
            n_atoms,
            first_step: first,
            save_interval_steps: interval,
            frames: 0,
            axis: Vec::with_capacity(n_atoms),
            bytes: Vec::with_capacity(4 * n_atoms),
        })
    }

    /// Bytes of one frame of `n_atoms` atoms: the unit cell record and three coordinate
    /// records.
    pub fn frame_bytes(n_atoms: usize) -> u64 {
        (4 + 48 + 4) + 3 * (4 + 4 * n_atoms as u64 + 4)
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames as usize
    }

    /// Appends a frame of positions in nm (one per atom) with the orthorhombic box edges in nm.
    pub fn write_frame(&mut self, positions_nm: &[[f64; 3]], box_nm: [f64; 3]) -> io::Result<()> {
        if positions_nm.len() != self.n_atoms {
            return Err(invalid(format!(
                "DCD frame has {} positions for {} atoms",
                positions_nm.len(),
                self.n_atoms
            )));
        }
        self.write_cell(box_nm)?;
        for a in 0..3 {
            self.axis.clear();
            self.axis
                .extend(positions_nm.iter().map(|r| (r[a] * ANGSTROM_PER_NM) as f32));
            self.write_axis()?;
        }
        self.frames += 1;
        self.patch_header()
    }

    /// Appends a frame of positions given as x0, y0, z0, x1, … in nm (a [`crate::Frame`]'s
    /// layout) with the orthorhombic box edges in nm.
    pub fn write_frame_f32(&mut self, positions_nm: &[f32], box_nm: [f64; 3]) -> io::Result<()> {
        if positions_nm.len() != 3 * self.n_atoms {
            return Err(invalid(format!(
                "DCD frame has {} coordinates for {} atoms",
                positions_nm.len(),
                self.n_atoms
            )));
        }
        self.write_cell(box_nm)?;
        for a in 0..3 {
            self.axis.clear();
            self.axis.extend(
                positions_nm
                    .chunks_exact(3)
                    .map(|r| (f64::from(r[a]) * ANGSTROM_PER_NM) as f32),
            );
            self.write_axis()?;
        }
        self.frames += 1;
        self.patch_header()
    }

    /// Flushes the sink and returns it; the header already counts every frame.
    pub fn finish(mut self) -> io::Result<W> {
        self.patch_header()?;
        self.sink.flush()?;
        Ok(self.sink)
    }

    /// The sink (for a file: to make it durable with `sync_data`).
    pub fn sink(&self) -> &W {
        &self.sink
    }

    fn write_cell(&mut self, box_nm: [f64; 3]) -> io::Result<()> {
        if box_nm.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(invalid(format!("DCD: box {box_nm:?} nm is not valid")));
        }
        if self.frames == i32::MAX {
            return Err(invalid("DCD: frame count exceeds 32 bits".into()));
        }
        let [a, b, c] = box_nm.map(|v| v * ANGSTROM_PER_NM);
        // A, cos γ, B, cos β, cos α, C: right angles have cosine 0.
        let cell = [a, 0.0, b, 0.0, 0.0, c];
        let mut payload = [0u8; 48];
        for (chunk, value) in payload.chunks_exact_mut(8).zip(cell) {
            chunk.copy_from_slice(&value.to_le_bytes());
        }
        record(&mut self.sink, &payload)
    }

    fn write_axis(&mut self) -> io::Result<()> {
        self.bytes.clear();
        for v in &self.axis {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
        record(&mut self.sink, &self.bytes)
    }

    /// Writes the frame count into NSET and the last frame's step into NSTEP, then returns to
    /// the end of the file.
    fn patch_header(&mut self) -> io::Result<()> {
        let end = self.sink.stream_position()?;
        let last_step = if self.frames > 0 {
            i64::from(self.first_step)
                + i64::from(self.frames - 1) * i64::from(self.save_interval_steps)
        } else {
            0
        };
        let last_step = i32::try_from(last_step).unwrap_or(i32::MAX);
        self.sink.seek(SeekFrom::Start(NSET_OFFSET))?;
        self.sink.write_all(&self.frames.to_le_bytes())?;
        self.sink.seek(SeekFrom::Start(NSTEP_OFFSET))?;
        self.sink.write_all(&last_step.to_le_bytes())?;
        self.sink.seek(SeekFrom::Start(end))?;
        Ok(())
    }
}

impl DcdWriter<File> {
    /// Continues `file`, a DCD this writer started with the same settings and default title,
    /// after its first `frames` frames (the count a checkpoint recorded): checks that the
    /// header is the one these settings write, cuts the file after those frames (dropping what
    /// a killed or stopped run wrote after its checkpoint) and appends from there. Fails with
    /// `InvalidData` when the file is another run's or holds fewer whole frames.
    pub fn resume(
        mut file: File,
        n_atoms: usize,
        timestep_ps: f64,
        save_interval_steps: u64,
        first_step: u64,
        frames: usize,
    ) -> io::Result<DcdWriter<File>> {
        let mut expected = io::Cursor::new(Vec::new());
        let fresh = DcdWriter::new(
            &mut expected,
            n_atoms,
            timestep_ps,
            save_interval_steps,
            first_step,
        )?;
        let (first_step, save_interval_steps) = (fresh.first_step, fresh.save_interval_steps);
        drop(fresh);
        let expected = expected.into_inner();
        let mut header = vec![0u8; expected.len()];
        file.seek(SeekFrom::Start(0))?;
        file.read_exact(&mut header)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("DCD header: {e}")))?;
        // NSET and NSTEP are the counts patched per frame; every other byte must agree.
        let counts = |k: usize| {
            (NSET_OFFSET as usize..NSET_OFFSET as usize + 4).contains(&k)
                || (NSTEP_OFFSET as usize..NSTEP_OFFSET as usize + 4).contains(&k)
        };
        if let Some(k) = (0..header.len()).find(|&k| !counts(k) && header[k] != expected[k]) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("DCD: the file is not this run's trajectory (header byte {k} differs)"),
            ));
        }
        let end = expected.len() as u64 + frames as u64 * Self::frame_bytes(n_atoms);
        let len = file.metadata()?.len();
        if len < end {
            let whole = (len.saturating_sub(expected.len() as u64)) / Self::frame_bytes(n_atoms);
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("DCD: the file holds {whole} whole frames; the checkpoint needs {frames}"),
            ));
        }
        file.set_len(end)?;
        file.seek(SeekFrom::Start(end))?;
        let frames = i32::try_from(frames)
            .map_err(|_| invalid(format!("DCD: {frames} frames exceed 32 bits")))?;
        let mut writer = DcdWriter {
            sink: file,
            n_atoms,
            first_step,
            save_interval_steps,
            frames,
            axis: Vec::with_capacity(n_atoms),
            bytes: Vec::with_capacity(4 * n_atoms),
        };
        writer.patch_header()?;
        Ok(writer)
    }
}
