//! Memory of a streamed trajectory: writing 10⁵ frames to a file keeps the process's peak
//! resident memory at the MCAP writer's chunk index (kept for the summary section, so that
//! viewers can seek), about 0.57 kB per frame whatever the frame's size; the frames themselves
//! go to disk as they are written. This file holds one test, so the process's peak is this
//! test's. `FRAMES=n` sets the count.

use std::collections::BTreeMap;
use std::io::BufWriter;

use traj::{Frame, Topology, TrajectoryWriter};

/// Peak resident set (VmHWM) of this process, bytes; None off Linux.
fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
}

#[test]
fn a_hundred_thousand_frames_stream_in_bounded_memory() {
    let particles = 30;
    let topology = Topology {
        description: "memory test".into(),
        particle: (0..particles as u32).collect(),
        labels: BTreeMap::new(),
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.mcap");
    let before = peak_rss_bytes();
    let file = std::fs::File::create(&path).unwrap();
    let mut writer =
        TrajectoryWriter::new(BufWriter::new(file), &topology, &BTreeMap::new()).unwrap();
    let frames: u64 = std::env::var("FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let mut frame = Frame {
        time: 0.0,
        step: 0,
        positions: vec![0.0; 3 * particles],
    };
    for k in 0..frames {
        frame.time = k as f64 * 0.01;
        frame.step = k;
        for (i, p) in frame.positions.iter_mut().enumerate() {
            *p = ((k as usize * 7 + i * 13) % 1000) as f32 * 0.01;
        }
        writer.write_frame(&frame).unwrap();
    }
    assert_eq!(writer.frames(), frames as usize);
    writer.finish().unwrap();
    let bytes = std::fs::metadata(&path).unwrap().len();
    let (_, read) = traj::stream_frames(
        std::io::BufReader::new(std::fs::File::open(&path).unwrap()),
        usize::MAX,
        |_| Ok(()),
    )
    .unwrap();
    assert_eq!(read as u64, frames);
    if let (Some(before), Some(after)) = (before, peak_rss_bytes()) {
        let grown = after.saturating_sub(before);
        println!(
            "{frames} frames of {particles} particles: {:.1} MB file, peak RSS {:.1} -> {:.1} MB (+{:.1} MB)",
            bytes as f64 / 1e6,
            before as f64 / 1e6,
            after as f64 / 1e6,
            grown as f64 / 1e6
        );
        // The chunk index: one small record per frame (measured slope 0.57 kB between 3·10⁴ and 10⁵ frames);
        // generous bound 1 kB per frame plus 8 MB.
        let bound = frames * 1024 + (8 << 20);
        assert!(grown < bound, "writing grew the peak by {} MB", grown >> 20);
    }
}
