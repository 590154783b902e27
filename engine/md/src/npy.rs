//! NumPy `.npy` output of per-atom vectors (N × 3 little-endian f64), the format OpenMM and
//! MDAnalysis users load with `numpy.load`.

use npyz::WriterBuilder;

use crate::vector::Vec3;

pub fn vectors_to_npy(rows: &[Vec3]) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::with_capacity(128 + rows.len() * 24);
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[rows.len() as u64, 3])
        .writer(&mut bytes)
        .begin_nd()?;
    writer.extend(rows.iter().flatten().copied())?;
    writer.finish()?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let rows = vec![[1.0, -2.0, 3.5], [0.25, 1e-300, f64::MAX]];
        let bytes = vectors_to_npy(&rows).unwrap();
        let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
        assert_eq!(npy.shape(), &[2, 3]);
        assert_eq!(npy.into_vec::<f64>().unwrap(), rows.concat());
    }
}
