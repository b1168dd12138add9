//! Two-dimensional `f32` `.npy` files (C order) that numpy loads: feature matrices, model arrays.

use crate::error::{Error, Result};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes a `rows x cols` `f32` array in C order to `writer` as `.npy`.
pub fn write_f32_2d_to<W: Write>(
    writer: W,
    rows: usize,
    cols: usize,
    data: &[f32],
) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    if data.len() != rows * cols {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} values for a {rows} x {cols} array", data.len()),
        ));
    }
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[rows as u64, cols as u64])
        .writer(writer)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

/// A temporary name beside `path` for writing before the final rename.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes a `rows x cols` `f32` array to `path` atomically (a temporary file renamed into place).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("a.npy");
/// sudav::features::npy::write_f32_2d(&path, 2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
/// let (rows, cols, data) = sudav::features::npy::read_f32_2d(&path).unwrap();
/// assert_eq!((rows, cols, data[5]), (2, 3, 6.0));
/// ```
pub fn write_f32_2d(path: &Path, rows: usize, cols: usize, data: &[f32]) -> Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut buf = BufWriter::new(file);
        write_f32_2d_to(&mut buf, rows, cols, data)?;
        let file = buf.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Reads a 2-D `f32` (`<f4`) C-order `.npy` file: `(rows, cols, data)`.
pub fn read_f32_2d(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let npy = npyz::NpyFile::new(BufReader::new(file))
        .map_err(|e| Error::parse(path, 0, format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 {
        return Err(Error::parse(
            path,
            0,
            format!("expected a 2-D array, found shape {shape:?}"),
        ));
    }
    if npy.order() != npyz::Order::C {
        return Err(Error::parse(
            path,
            0,
            "expected C order, found Fortran order",
        ));
    }
    let (rows, cols) = (shape[0] as usize, shape[1] as usize);
    let dtype = npy.dtype().descr();
    let reader = npy.data::<f32>().map_err(|_| {
        Error::parse(
            path,
            0,
            format!("expected float32 values, found dtype {dtype}"),
        )
    })?;
    let data = reader
        .collect::<std::io::Result<Vec<f32>>>()
        .map_err(|e| Error::parse(path, 0, format!("bad data: {e}")))?;
    if data.len() != rows * cols {
        return Err(Error::parse(
            path,
            0,
            format!("{} values for shape {rows} x {cols}", data.len()),
        ));
    }
    Ok((rows, cols, data))
}
