//! DCD files written by `traj::dcd` read back by an independent little reader that follows the
//! CHARMM layout: record markers, the ICNTRL header fields, title, atom count, unit cell
//! records and coordinates round-tripping at f32 precision in Å.
//!
//! Setting `CPDMD_DCD_SAMPLE=/path/file.dcd` makes `sample_for_external_readers` leave a
//! 3-frame, 5-atom file there for checking with VMD or MDAnalysis.

use std::io::{Cursor, Seek, SeekFrom, Write};

use traj::dcd::{DcdWriter, PS_PER_AKMA};

/// A parsed DCD file.
#[derive(Debug)]
struct Dcd {
    icntrl: [i32; 20],
    delta_akma: f32,
    titles: Vec<String>,
    n_atoms: usize,
    /// Per frame: the unit cell record and x, y, z in Å.
    frames: Vec<([f64; 6], Vec<[f32; 3]>)>,
}

struct Records<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Records<'a> {
    fn next(&mut self) -> Option<&'a [u8]> {
        if self.at == self.bytes.len() {
            return None;
        }
        let word = |at: usize| u32::from_le_bytes(self.bytes[at..at + 4].try_into().unwrap());
        let length = word(self.at) as usize;
        let payload = &self.bytes[self.at + 4..self.at + 4 + length];
        assert_eq!(
            word(self.at + 4 + length) as usize,
            length,
            "closing record marker at byte {}",
            self.at + 4 + length
        );
        self.at += 8 + length;
        Some(payload)
    }
}

fn i32_at(bytes: &[u8], k: usize) -> i32 {
    i32::from_le_bytes(bytes[4 * k..4 * k + 4].try_into().unwrap())
}

fn read_dcd(bytes: &[u8]) -> Dcd {
    let mut records = Records { bytes, at: 0 };
    let header = records.next().unwrap();
    assert_eq!(header.len(), 84);
    assert_eq!(&header[..4], b"CORD");
    let icntrl: [i32; 20] = std::array::from_fn(|k| i32_at(&header[4..], k));
    let delta_akma = f32::from_le_bytes(header[4 + 36..4 + 40].try_into().unwrap());

    let title = records.next().unwrap();
    let n_titles = i32_at(title, 0) as usize;
    assert_eq!(title.len(), 4 + 80 * n_titles);
    let titles = (0..n_titles)
        .map(|k| String::from_utf8(title[4 + 80 * k..4 + 80 * (k + 1)].to_vec()).unwrap())
        .collect();

    let atoms = records.next().unwrap();
    assert_eq!(atoms.len(), 4);
    let n_atoms = i32_at(atoms, 0) as usize;

    let mut frames = Vec::new();
    while let Some(cell) = records.next() {
        assert_eq!(cell.len(), 48, "unit cell record");
        let cell: [f64; 6] =
            std::array::from_fn(|k| f64::from_le_bytes(cell[8 * k..8 * k + 8].try_into().unwrap()));
        let axes: Vec<Vec<f32>> = (0..3)
            .map(|_| {
                let record = records.next().expect("x, y and z records");
                assert_eq!(record.len(), 4 * n_atoms);
                record
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect()
            })
            .collect();
        let positions = (0..n_atoms)
            .map(|i| [axes[0][i], axes[1][i], axes[2][i]])
            .collect();
        frames.push((cell, positions));
    }
    Dcd {
        icntrl,
        delta_akma,
        titles,
        n_atoms,
        frames,
    }
}

fn frame_positions(n_atoms: usize, frame: usize) -> Vec<[f64; 3]> {
    (0..n_atoms)
        .map(|i| {
            let t = (i * 7 + frame * 13) as f64;
            [
                0.1 + 0.37 * (t * 0.1).sin().abs() * 6.0,
                -0.5 + 0.013 * t,
                9.1 * ((t * 0.7).cos() * 0.5 + 0.5),
            ]
        })
        .collect()
}

fn write(n_atoms: usize, frames: usize, first_step: u64) -> Vec<u8> {
    let mut writer =
        DcdWriter::new(Cursor::new(Vec::new()), n_atoms, 0.002, 500, first_step).unwrap();
    for k in 0..frames {
        let box_nm = [6.2, 6.2, 9.1 + 0.01 * k as f64];
        writer
            .write_frame(&frame_positions(n_atoms, k), box_nm)
            .unwrap();
    }
    assert_eq!(writer.frames(), frames);
    writer.finish().unwrap().into_inner()
}

#[test]
fn header_records_and_coordinates_round_trip() {
    let n_atoms = 37;
    let bytes = write(n_atoms, 4, 1000);
    let dcd = read_dcd(&bytes);
    assert_eq!(dcd.icntrl[0], 4, "NSET");
    assert_eq!(dcd.icntrl[1], 1000, "ISTART: the first frame's step");
    assert_eq!(dcd.icntrl[2], 500, "NSAVC");
    assert_eq!(
        dcd.icntrl[3],
        1000 + 3 * 500,
        "NSTEP: the last frame's step"
    );
    assert_eq!(dcd.icntrl[8], 0, "NAMNF");
    assert_eq!(dcd.icntrl[10], 1, "unit cell flag");
    assert_eq!(dcd.icntrl[11], 0, "no fourth dimension");
    assert_eq!(dcd.icntrl[19], 24, "CHARMM version");
    for k in [4, 5, 6, 7, 12, 13, 14, 15, 16, 17, 18] {
        assert_eq!(dcd.icntrl[k], 0, "ICNTRL[{k}]");
    }
    // 2 fs in AKMA units (48.88821 fs each).
    assert!((f64::from(dcd.delta_akma) - 2.0 / 48.888_21).abs() < 1e-7);
    assert!((f64::from(dcd.delta_akma) * PS_PER_AKMA - 0.002).abs() < 1e-9);
    assert_eq!(dcd.titles.len(), 2);
    assert!(
        dcd.titles
            .iter()
            .all(|t| t.starts_with("REMARKS") && t.len() == 80)
    );
    assert_eq!(dcd.n_atoms, n_atoms);
    assert_eq!(dcd.frames.len(), 4);
    for (k, (cell, positions)) in dcd.frames.iter().enumerate() {
        // A, cos γ, B, cos β, cos α, C in Å.
        let c = 91.0 + 0.1 * k as f64;
        assert_eq!(cell[1], 0.0);
        assert_eq!(cell[3], 0.0);
        assert_eq!(cell[4], 0.0);
        assert!((cell[0] - 62.0).abs() < 1e-12 && (cell[2] - 62.0).abs() < 1e-12);
        assert!((cell[5] - c).abs() < 1e-12, "{} vs {c}", cell[5]);
        for (read, written) in positions.iter().zip(frame_positions(n_atoms, k)) {
            for a in 0..3 {
                let angstrom = written[a] * 10.0;
                let error = (f64::from(read[a]) - angstrom).abs();
                assert!(
                    error <= f64::from(f32::EPSILON) * angstrom.abs().max(1.0),
                    "frame {k}: {} Å vs {angstrom} Å",
                    read[a]
                );
            }
        }
    }
    // Nothing but the records: 84 + 164 + 4 bytes of header records (each + 8 markers), then
    // per frame 48 + 3 · 4N bytes (+ 4 · 8 markers).
    let header = (84 + 8) + (4 + 2 * 80 + 8) + (4 + 8);
    let frame = (48 + 8) + 3 * (4 * n_atoms + 8);
    assert_eq!(bytes.len(), header + 4 * frame);
}

#[test]
fn flat_f32_frames_match_vec3_frames() {
    let n_atoms = 11;
    // Positions that are exact f32 values give identical files through either entry point.
    let positions: Vec<[f64; 3]> = frame_positions(n_atoms, 2)
        .iter()
        .map(|r| r.map(|v| f64::from(v as f32)))
        .collect();
    let flat: Vec<f32> = positions.iter().flatten().map(|&v| v as f32).collect();
    let box_nm = [3.0, 3.25, 4.5];
    let mut a = DcdWriter::new(Cursor::new(Vec::new()), n_atoms, 0.001, 10, 0).unwrap();
    a.write_frame(&positions, box_nm).unwrap();
    let mut b = DcdWriter::new(Cursor::new(Vec::new()), n_atoms, 0.001, 10, 0).unwrap();
    b.write_frame_f32(&flat, box_nm).unwrap();
    assert_eq!(
        a.finish().unwrap().into_inner(),
        b.finish().unwrap().into_inner()
    );
}

#[test]
fn fs_sized_frames() {
    // Records longer than 64 KiB (37,001 atoms: 148,004 bytes per axis) and an empty file.
    let bytes = write(37_001, 2, 0);
    let dcd = read_dcd(&bytes);
    assert_eq!(dcd.n_atoms, 37_001);
    assert_eq!(dcd.frames.len(), 2);
    assert_eq!(dcd.icntrl[0], 2);
    assert_eq!(dcd.icntrl[3], 500);
    let empty = read_dcd(&write(5, 0, 0));
    assert_eq!(empty.icntrl[0], 0);
    assert_eq!(empty.icntrl[3], 0);
    assert!(empty.frames.is_empty());
}

#[test]
fn header_counts_frames_as_they_are_written() {
    // A file whose writer never finishes (a crash, a cancelled job) still says how many frames
    // it has.
    let path = std::env::temp_dir().join(format!("cpdmd-dcd-test-{}.dcd", std::process::id()));
    let file = std::fs::File::create(&path).unwrap();
    let mut writer = DcdWriter::new(file, 3, 0.002, 100, 100).unwrap();
    for k in 0..3 {
        writer
            .write_frame(&frame_positions(3, k), [2.0, 2.0, 2.0])
            .unwrap();
        let dcd = read_dcd(&std::fs::read(&path).unwrap());
        assert_eq!(dcd.icntrl[0] as usize, k + 1);
        assert_eq!(dcd.frames.len(), k + 1);
        assert_eq!(dcd.icntrl[3] as usize, 100 + 100 * k);
    }
    drop(writer);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn remarks_are_80_character_lines() {
    let remarks = vec![
        "REMARKS short".to_string(),
        format!("REMARKS {}", "x".repeat(100)),
        "REMARKS non-ASCII Å".to_string(),
    ];
    let writer =
        DcdWriter::with_remarks(Cursor::new(Vec::new()), 2, 0.002, 1, 0, &remarks).unwrap();
    let dcd = read_dcd(&writer.finish().unwrap().into_inner());
    assert_eq!(dcd.titles.len(), 3);
    assert_eq!(dcd.titles[0].trim_end(), "REMARKS short");
    assert_eq!(dcd.titles[1], format!("REMARKS {}", "x".repeat(72)));
    assert_eq!(dcd.titles[2].trim_end(), "REMARKS non-ASCII ?");
}

#[test]
fn invalid_input_is_refused() {
    let sink = || Cursor::new(Vec::new());
    assert!(DcdWriter::new(sink(), 0, 0.002, 1, 0).is_err(), "no atoms");
    assert!(
        DcdWriter::new(sink(), 3, 0.0, 1, 0).is_err(),
        "zero time step"
    );
    assert!(
        DcdWriter::new(sink(), 3, f64::NAN, 1, 0).is_err(),
        "NaN time step"
    );
    assert!(
        DcdWriter::new(sink(), 3, 0.002, 0, 0).is_err(),
        "zero interval"
    );
    assert!(
        DcdWriter::new(sink(), 3, 0.002, 1, 1 << 31).is_err(),
        "step past i32"
    );
    let mut offset = sink();
    offset.write_all(b"junk").unwrap();
    assert!(
        DcdWriter::new(offset, 3, 0.002, 1, 0).is_err(),
        "sink not at its start"
    );
    let mut writer = DcdWriter::new(sink(), 3, 0.002, 1, 0).unwrap();
    assert!(
        writer
            .write_frame(&frame_positions(2, 0), [1.0; 3])
            .is_err()
    );
    assert!(writer.write_frame_f32(&[0.0; 8], [1.0; 3]).is_err());
    assert!(
        writer
            .write_frame(&frame_positions(3, 0), [1.0, f64::NAN, 1.0])
            .is_err()
    );
    assert_eq!(writer.frames(), 0);
    writer
        .write_frame(&frame_positions(3, 0), [1.0; 3])
        .unwrap();
    let mut bytes = writer.finish().unwrap();
    bytes.seek(SeekFrom::Start(0)).unwrap();
    assert_eq!(read_dcd(bytes.get_ref()).frames.len(), 1);
}

#[test]
fn sample_for_external_readers() {
    let Some(path) = std::env::var_os("CPDMD_DCD_SAMPLE") else {
        return;
    };
    let file = std::fs::File::create(path).unwrap();
    let mut writer = DcdWriter::new(std::io::BufWriter::new(file), 5, 0.002, 500, 500).unwrap();
    for k in 0..3 {
        let positions: Vec<[f64; 3]> = (0..5)
            .map(|i| [0.1 * i as f64, 0.2 * k as f64, 1.0 + 0.01 * i as f64])
            .collect();
        writer.write_frame(&positions, [6.2, 6.2, 9.1]).unwrap();
    }
    writer.finish().unwrap();
}

/// A run stopped after its checkpoint (at 2 frames) that wrote a frame and part of another
/// before it stopped continues from the checkpoint to the bytes of an uninterrupted file; a
/// file of other settings, or with fewer frames than the checkpoint, is refused.
#[test]
fn a_resumed_file_continues_to_the_bytes_of_an_uninterrupted_one() {
    let frame = |k: usize| -> Vec<f32> { (0..12).map(|i| (i * k) as f32 * 0.01).collect() };
    let box_nm = [3.0, 3.0, 4.0];
    let dir = tempfile::tempdir().unwrap();
    let whole_path = dir.path().join("whole.dcd");
    let mut whole =
        DcdWriter::new(std::fs::File::create(&whole_path).unwrap(), 4, 0.001, 10, 0).unwrap();
    for k in 0..5 {
        whole.write_frame_f32(&frame(k), box_nm).unwrap();
    }
    whole.finish().unwrap();

    let path = dir.path().join("stopped.dcd");
    let mut stopped =
        DcdWriter::new(std::fs::File::create(&path).unwrap(), 4, 0.001, 10, 0).unwrap();
    for k in 0..3 {
        stopped.write_frame_f32(&frame(k), box_nm).unwrap();
    }
    let mut file = stopped.finish().unwrap();
    file.write_all(&[7u8; 25]).unwrap();
    drop(file);
    let reopen = || {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .unwrap()
    };
    let mut resumed = DcdWriter::resume(reopen(), 4, 0.001, 10, 0, 2).unwrap();
    assert_eq!(resumed.frames(), 2);
    for k in 2..5 {
        resumed.write_frame_f32(&frame(k), box_nm).unwrap();
    }
    resumed.finish().unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&whole_path).unwrap()
    );

    let other = DcdWriter::resume(reopen(), 4, 0.002, 10, 0, 2)
        .map(|_| ())
        .unwrap_err();
    assert!(other.to_string().contains("not this run's"), "{other}");
    let short = DcdWriter::resume(reopen(), 4, 0.001, 10, 0, 9)
        .map(|_| ())
        .unwrap_err();
    assert!(
        short.to_string().contains("holds 5 whole frames"),
        "{short}"
    );
}
