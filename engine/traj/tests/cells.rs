//! The readers of CPD particles with cell labels on dumps LAMMPS wrote (`tests/data/README.md`
//! says how): the sorted and the scaled, unsorted dump of the same run agree; the same frames
//! as extended XYZ read back the same; a cut file, a foreign file and a bad line name the frame
//! and the line.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use traj::read::Format;
use traj::read::cells::{self, CellFrame, CellFrameReader};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn read_all(path: &Path, format: Format) -> Result<Vec<CellFrame>, traj::read::ReadError> {
    let mut reader: Box<dyn CellFrameReader> = cells::open(path, format)?;
    let mut frames = Vec::new();
    let mut frame = CellFrame::default();
    while reader.read_next(&mut frame)? {
        frames.push(frame.clone());
    }
    Ok(frames)
}

fn largest_difference(a: &CellFrame, b: &CellFrame) -> f64 {
    a.positions
        .iter()
        .zip(&b.positions)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn the_sorted_and_the_scaled_unsorted_dump_give_the_same_frames() {
    let sorted = read_all(&data("cpd_small.dump"), Format::LammpsDump).unwrap();
    let scaled = read_all(&data("cpd_small_scaled.dump"), Format::LammpsDump).unwrap();
    assert_eq!(sorted.len(), 3);
    assert_eq!(scaled.len(), 3);
    for (k, (a, b)) in sorted.iter().zip(&scaled).enumerate() {
        assert_eq!(a.step, 10 * k as i64);
        assert_eq!(b.step, a.step);
        assert_eq!(a.time, None);
        assert_eq!(b.time, Some(0.001 * a.step as f64));
        assert_eq!(a.ids, (1..=12).collect::<Vec<u64>>());
        assert_eq!(b.ids, a.ids);
        assert_eq!(a.cells, [1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3]);
        assert_eq!(b.cells, a.cells);
        assert_eq!(
            a.types.as_deref(),
            Some(&[1, 1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2][..])
        );
        assert_eq!(b.types, None);
        let bounds = a.bounds.unwrap();
        assert_eq!(bounds.periodic, [false, false, true]);
        assert_eq!((bounds.lo, bounds.lengths()), ([0.0; 3], [6.0; 3]));
        // xs printed with 6 digits, times a 6 σ box. The particles did not cross z's
        // periodic boundary (xu = x).
        assert!(largest_difference(a, b) < 6.0 * 5e-7, "frame {k}");
    }
    assert_eq!(
        sorted[0].positions[0],
        [3.128594621, 4.289789749, 2.496318911]
    );
    assert!(largest_difference(&sorted[0], &sorted[2]) > 1e-3);
}

#[test]
fn a_scan_reports_particles_cells_steps_and_the_box() {
    let summary = cells::scan(&data("cpd_small.dump"), Format::LammpsDump).unwrap();
    assert_eq!(
        (
            summary.particles,
            summary.cells,
            summary.frames,
            summary.first_step,
            summary.last_step,
            summary.has_types
        ),
        (12, 3, 3, 0, 20, true)
    );
    assert_eq!(summary.bounds.unwrap().periodic, [false, false, true]);
}

/// The frames as extended XYZ, with 17 significant digits.
fn as_xyz(frames: &[CellFrame]) -> String {
    let mut out = String::new();
    for f in frames {
        let b = f.bounds.unwrap();
        let l = b.lengths();
        let pbc = b.periodic.map(|p| if p { "T" } else { "F" }).join(" ");
        let _ = writeln!(
            out,
            "{}\nLattice=\"{} 0 0 0 {} 0 0 0 {}\" Properties=species:S:1:pos:R:3:mol:I:1:id:I:1:aggregate:I:1 pbc=\"{pbc}\" step={}",
            f.ids.len(),
            l[0],
            l[1],
            l[2],
            f.step
        );
        // Reversed: the reader sorts by id.
        for i in (0..f.ids.len()).rev() {
            let p = f.positions[i];
            let kind = f.types.as_ref().unwrap()[i];
            let _ = writeln!(
                out,
                "CP {:e} {:e} {:e} {} {} {kind}",
                p[0], p[1], p[2], f.cells[i], f.ids[i]
            );
        }
    }
    out
}

#[test]
fn extended_xyz_of_the_same_frames_reads_back_the_same() {
    let frames = read_all(&data("cpd_small.dump"), Format::LammpsDump).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("frames.xyz");
    std::fs::write(&path, as_xyz(&frames)).unwrap();
    let again = read_all(&path, Format::Xyz).unwrap();
    assert_eq!(again, frames);
    let summary = cells::scan(&path, Format::Xyz).unwrap();
    assert_eq!((summary.frames, summary.cells), (3, 3));

    // Plain `name x y z cell` lines with a title: numbered in file order, no box, frame
    // index as step.
    std::fs::write(
        &path,
        "2\nmy title\nA 0 0 0 1\nA 1 0 0 1\n2\n\nA 0 1 0 1\nA 1 1 0 1\n",
    )
    .unwrap();
    let plain = read_all(&path, Format::Xyz).unwrap();
    assert_eq!(plain.len(), 2);
    assert_eq!(
        (
            plain[1].step,
            &plain[1].ids,
            plain[1].bounds,
            &plain[1].types
        ),
        (1, &vec![1, 2], None, &None)
    );
    assert_eq!(plain[1].positions[1], [1.0, 1.0, 0.0]);
}

#[test]
fn a_cut_dump_names_the_frame_and_the_line_where_it_ends() {
    let text = std::fs::read_to_string(data("cpd_small.dump")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // 21 lines per frame: stop after 5 of frame 2's 12 atoms.
    let cut = lines[..2 * 21 + 9 + 5].join("\n") + "\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.dump");
    std::fs::write(&path, cut).unwrap();
    let e = read_all(&path, Format::LammpsDump).unwrap_err();
    assert_eq!(e.frame, Some(2), "{e}");
    assert!(
        e.reason.contains("after line 56") && e.reason.contains("atom 6 of 12"),
        "{e}"
    );
    assert!(e.reason.contains("truncated"), "{e}");
    let e = cells::scan(&path, Format::LammpsDump).unwrap_err();
    assert_eq!(e.frame, Some(2), "{e}");

    // Cut inside an atom's line.
    std::fs::write(&path, &text[..text.find("\n2 1 1 ").unwrap() + 6]).unwrap();
    let e = read_all(&path, Format::LammpsDump).unwrap_err();
    assert_eq!(
        e.to_string(),
        "frame 0: line 11: the file ends inside this line (3 values where ITEM: ATOMS names 6 \
         columns): it is truncated"
    );

    // Cut inside the header, after ITEM: NUMBER OF ATOMS.
    std::fs::write(&path, lines[..21 + 3].join("\n")).unwrap();
    let e = read_all(&path, Format::LammpsDump).unwrap_err();
    assert_eq!(e.frame, Some(1), "{e}");
    assert!(e.reason.contains("the number of atoms"), "{e}");
}

#[test]
fn bad_lines_and_foreign_files_name_the_frame_and_the_line() {
    let text = std::fs::read_to_string(data("cpd_small.dump")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.dump");
    let error = |text: &str| {
        std::fs::write(&path, text).unwrap();
        read_all(&path, Format::LammpsDump).unwrap_err().to_string()
    };
    let nan = text.replacen("3.128594621", "nan", 1);
    assert_eq!(
        error(&nan),
        "frame 0: line 10: x = NaN is not a finite number"
    );
    let short = text.replacen("3.128594621 ", "", 1);
    assert!(error(&short).starts_with("frame 0: line 10: 5 values where ITEM: ATOMS names 6"));
    let no_mol = text.replace("id mol type", "id type type");
    assert!(error(&no_mol).contains("line 9: ITEM: ATOMS id type type xu yu zu has no mol"));
    let twice = text.replacen("\n2 1 1 ", "\n1 1 1 ", 1);
    assert!(error(&twice).contains("frame 0: particle id 1 appears twice"));
    let triclinic = text.replace("BOX BOUNDS mm ff pp", "BOX BOUNDS xy xz yz mm ff pp");
    assert!(error(&triclinic).contains("triclinic"));
    // Frame 1 drops particle 12 for another.
    let at = text.match_indices("\n12 3 2 ").nth(1).unwrap().0;
    let other = format!("{}\n13 3 2 {}", &text[..at], &text[at + 8..]);
    std::fs::write(&path, &other).unwrap();
    let e = cells::scan(&path, Format::LammpsDump).unwrap_err();
    assert_eq!(
        e.to_string(),
        "frame 1: particle id 13 where frame 0 has id 12 (the frames hold other particles)"
    );
    // A DCD is neither a dump nor an XYZ file.
    let dcd = data("water216_mdanalysis.dcd");
    assert_eq!(
        read_all(&dcd, Format::LammpsDump).unwrap_err().to_string(),
        "frame 0: line 1: not UTF-8 text (a binary file?)"
    );
    let gro = data("water216.gro");
    assert!(
        read_all(&gro, Format::LammpsDump)
            .unwrap_err()
            .to_string()
            .contains("line 1: expected an `ITEM:` line")
    );
    assert!(read_all(&dcd, Format::Xyz).is_err());
    // The MD readers refuse the CPD formats, and the other way round.
    assert!(traj::read::open(&data("cpd_small.dump"), Format::LammpsDump).is_err());
    assert!(cells::open(&dcd, Format::Dcd).is_err());
}
