//! numpy `.npy` files, the one reader and writer of feature matrices, labels and model arrays.
//!
//! Files are written atomically and fsynced ([`crate::atomic::Options::DURABLE`]): a C- or
//! Fortran-order array of little-endian `f4`/`f8` with numpy's own header layout, so
//! `numpy.load` reads them and numpy writes the same bytes. Reader errors name the file and what
//! was wrong: the shape, the dtype or the order.

use crate::atomic::{self, Options};
use crate::{Error, Result};
use npyz::WriterBuilder;
use std::fs::File;
use std::io::{self, BufReader, Write};
use std::path::Path;

/// The memory order of a 2-D array's values in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Row-major (numpy's default).
    C,
    /// Column-major (`fortran_order: True`).
    Fortran,
}

impl From<Order> for npyz::Order {
    fn from(o: Order) -> npyz::Order {
        match o {
            Order::C => npyz::Order::C,
            Order::Fortran => npyz::Order::Fortran,
        }
    }
}

/// A value type of the arrays: `f32` (`<f4`) or `f64` (`<f8`).
pub trait Element: npyz::AutoSerialize + npyz::Deserialize + Copy {}
impl Element for f32 {}
impl Element for f64 {}

/// Writes `data` as an array of `shape` in `order` to `writer` (no atomicity: see [`write`]).
pub fn write_to<T: Element, W: Write>(
    writer: W,
    shape: &[u64],
    data: &[T],
    order: Order,
) -> io::Result<()> {
    let n: u64 = shape.iter().product();
    if data.len() as u64 != n {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} values for an array of shape {shape:?}", data.len()),
        ));
    }
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .order(order.into())
        .writer(writer)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

/// Writes `data` as an array of `shape` in `order` to `path`, atomically and fsynced.
pub fn write<T: Element>(path: &Path, shape: &[u64], data: &[T], order: Order) -> Result<()> {
    atomic::write_with(path, Options::DURABLE, |w| write_to(w, shape, data, order))
}

/// Writes a `rows x cols` `f32` matrix in C order to `path` (atomically).
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("a.npy");
/// sudav::npy::write_f32_2d(&path, 2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
/// let (rows, cols, data) = sudav::npy::read_f32_2d(&path).unwrap();
/// assert_eq!((rows, cols, data[5]), (2, 3, 6.0));
/// ```
pub fn write_f32_2d(path: &Path, rows: usize, cols: usize, data: &[f32]) -> Result<()> {
    write(path, &[rows as u64, cols as u64], data, Order::C)
}

/// The shape in the header of the `.npy` file `file`, read without trusting it (`None` when the
/// header cannot be read this way: the full parser then says what is wrong).
fn header_shape(file: &mut File) -> Option<(Vec<u64>, u64, usize)> {
    use std::io::{Read, Seek};
    let mut start = [0u8; 12];
    file.read_exact(&mut start).ok()?;
    file.rewind().ok()?;
    if &start[..6] != b"\x93NUMPY" {
        return None;
    }
    let (len, offset) = match start[6] {
        1 => (usize::from(u16::from_le_bytes([start[8], start[9]])), 10),
        _ => (
            u32::from_le_bytes([start[8], start[9], start[10], start[11]]) as usize,
            12,
        ),
    };
    let mut header = vec![0u8; len.min(1 << 16) + offset];
    file.read_exact(&mut header).ok()?;
    file.rewind().ok()?;
    let text = String::from_utf8_lossy(&header[offset..]);
    let after = &text[text.find("'shape'")? + 7..];
    let tuple = &after[after.find('(')? + 1..];
    let tuple = &tuple[..tuple.find(')')?];
    let shape = tuple
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<u64>().ok())
        .collect::<Option<Vec<u64>>>()?;
    let descr = &text[text.find("'descr'")? + 7..];
    let descr = &descr[descr.find('\'')? + 1..];
    let descr = &descr[..descr.find('\'')?];
    let item: u64 = descr
        .trim_start_matches(['<', '>', '|', '='])
        .get(1..)?
        .parse()
        .ok()?;
    Some((shape, item, offset + len))
}

/// Refuses a header whose shape holds more values than the file has bytes for (a crafted or
/// truncated file), before anything is allocated for them: the product of the shape overflows,
/// or the data would be larger than the file.
fn check_size(path: &Path, file: &mut File) -> Result<()> {
    let Some((shape, item, header_len)) = header_shape(file) else {
        return Ok(());
    };
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let bytes = shape
        .iter()
        .try_fold(1u64, |n, &dim| n.checked_mul(dim))
        .and_then(|n| n.checked_mul(item));
    match bytes {
        Some(b) if b <= file_len.saturating_sub(header_len as u64) => Ok(()),
        Some(b) => Err(Error::parse(
            path,
            0,
            format!(
                "shape {shape:?} needs {b} bytes of data, but the file has {}",
                file_len.saturating_sub(header_len as u64)
            ),
        )),
        None => Err(Error::parse(
            path,
            0,
            format!("shape {shape:?} is too large (the number of values overflows)"),
        )),
    }
}

/// Opens an `.npy` file and reads its header.
fn open(path: &Path) -> Result<npyz::NpyFile<BufReader<File>>> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    check_size(path, &mut file)?;
    npyz::NpyFile::new(BufReader::with_capacity(1 << 20, file))
        .map_err(|e| Error::parse(path, 0, format!("not a .npy file: {e}")))
}

fn order_of<R: io::Read>(npy: &npyz::NpyFile<R>) -> Order {
    match npy.order() {
        npyz::Order::C => Order::C,
        npyz::Order::Fortran => Order::Fortran,
    }
}

/// The values of an opened file as `T`; a dtype other than `T`'s is an error naming both.
fn values<T: Element, R: io::Read>(path: &Path, npy: npyz::NpyFile<R>) -> Result<Vec<T>> {
    let found = dtype_name(&npy.dtype());
    let want = dtype_name(&<T as npyz::AutoSerialize>::default_dtype());
    let reader = npy
        .data::<T>()
        .map_err(|_| Error::parse(path, 0, format!("dtype {found}, expected {want}")))?;
    reader
        .collect::<io::Result<Vec<T>>>()
        .map_err(|e| Error::parse(path, 0, format!("bad data: {e}")))
}

/// A dtype as numpy spells it (`<f4`).
fn dtype_name(dtype: &npyz::DType) -> String {
    match dtype {
        npyz::DType::Plain(t) => t.to_string(),
        other => other.descr(),
    }
}

/// Whether an opened file holds 8-byte floats (`<f8`, `>f8`).
fn is_f8<R: io::Read>(npy: &npyz::NpyFile<R>) -> bool {
    dtype_name(&npy.dtype()).ends_with("f8")
}

/// Reads an array of exactly `shape` and dtype `T`, as stored (Fortran order stays
/// column-major), with its order.
pub fn read<T: Element>(path: &Path, shape: &[u64]) -> Result<(Vec<T>, Order)> {
    let npy = open(path)?;
    if npy.shape() != shape {
        return Err(Error::parse(
            path,
            0,
            format!("shape {:?}, expected {shape:?}", npy.shape()),
        ));
    }
    let order = order_of(&npy);
    Ok((values(path, npy)?, order))
}

/// The `(rows, cols)` of a file that must hold a 2-D matrix.
fn matrix_shape<R: io::Read>(path: &Path, npy: &npyz::NpyFile<R>) -> Result<(usize, usize)> {
    match *npy.shape() {
        [rows, cols] => Ok((rows as usize, cols as usize)),
        ref shape => Err(Error::parse(
            path,
            0,
            format!("shape {shape:?}, expected a 2-D (frames, features) matrix"),
        )),
    }
}

/// Reads a 2-D `f32` (`<f4`) C-order file: `(rows, cols, data)`.
pub fn read_f32_2d(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let npy = open(path)?;
    let (rows, cols) = matrix_shape(path, &npy)?;
    if npy.order() != npyz::Order::C {
        return Err(Error::parse(
            path,
            0,
            "expected C order, found Fortran order",
        ));
    }
    let data: Vec<f32> = values(path, npy)?;
    if data.len() != rows * cols {
        return Err(Error::parse(
            path,
            0,
            format!("{} values for shape {rows} x {cols}", data.len()),
        ));
    }
    Ok((rows, cols, data))
}

/// Reads a 2-D feature matrix `(n, d)` of `f4` or `f8` in C or Fortran order, returned as
/// row-major `f32` with `d`.
pub fn read_matrix_f32(path: &Path) -> Result<(Vec<f32>, usize)> {
    let npy = open(path)?;
    let (n, d) = matrix_shape(path, &npy)?;
    let order = order_of(&npy);
    let v: Vec<f32> = if is_f8(&npy) {
        values::<f64, _>(path, npy)?
            .into_iter()
            .map(|x| x as f32)
            .collect()
    } else {
        values(path, npy)?
    };
    let v = match order {
        Order::C => v,
        Order::Fortran => {
            let mut r = vec![0.0f32; n * d];
            for j in 0..d {
                for i in 0..n {
                    r[i * d + j] = v[j * n + i];
                }
            }
            r
        }
    };
    Ok((v, d))
}

/// Reads a 1-D vector of `f4` or `f8` as `f64`.
pub fn read_vector_f64(path: &Path) -> Result<Vec<f64>> {
    let npy = open(path)?;
    if npy.shape().len() != 1 {
        return Err(Error::parse(
            path,
            0,
            format!("shape {:?}, expected a vector", npy.shape()),
        ));
    }
    if dtype_name(&npy.dtype()).ends_with("f4") {
        Ok(values::<f32, _>(path, npy)?
            .into_iter()
            .map(f64::from)
            .collect())
    } else {
        values(path, npy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
    }

    /// The header dictionary of a file's bytes, and where its data starts.
    fn header(bytes: &[u8]) -> (String, usize) {
        let len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        let text = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        (text.trim_end().to_string(), 10 + len)
    }

    #[test]
    fn arrays_round_trip_in_both_orders() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let m: Vec<f64> = (0..6).map(f64::from).collect();
        write(&p, &[2, 3], &m, Order::Fortran).unwrap();
        assert_eq!(
            read::<f64>(&p, &[2, 3]).unwrap(),
            (m.clone(), Order::Fortran)
        );
        // Column-major (0 2 4 / 1 3 5) comes back row-major from the lenient reader.
        let (rows, d) = read_matrix_f32(&p).unwrap();
        assert_eq!((rows, d), (vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0], 3));
        write(&p, &[6], &m, Order::C).unwrap();
        assert_eq!(read_vector_f64(&p).unwrap(), m);
        let f: Vec<f32> = (0..6).map(|i| i as f32 * 0.5).collect();
        write_f32_2d(&p, 3, 2, &f).unwrap();
        assert_eq!(read_f32_2d(&p).unwrap(), (3, 2, f.clone()));
        assert_eq!(read_matrix_f32(&p).unwrap(), (f, 2));
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporary left");
    }

    #[test]
    fn files_match_numpys_data_bytes_and_todays_header() {
        // A matrix numpy wrote: the same values written here give numpy's data bytes and a
        // header with the same dtype, order and shape.
        let src = data("features20.npy");
        let numpy = std::fs::read(&src).unwrap();
        let (rows, cols, values) = read_f32_2d(&src).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.npy");
        write_f32_2d(&p, rows, cols, &values).unwrap();
        let ours = std::fs::read(&p).unwrap();
        let (nh, nstart) = header(&numpy);
        let (oh, ostart) = header(&ours);
        assert_eq!(&ours[ostart..], &numpy[nstart..], "data bytes");
        assert_eq!((ostart, nstart), (128, 128), "data aligned to 64 bytes");
        let squash = |s: &str| s.replace([' ', ','], "");
        assert_eq!(squash(&oh), squash(&nh));
        // The exact bytes sudav writes: numpy's layout (header padded to 64 bytes), but the
        // shape spelt `(2, 3, )` where numpy writes `(2, 3)`; both read either.
        write(&p, &[2, 3], &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0], Order::C).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let mut want = b"\x93NUMPY\x01\x00\x76\x00".to_vec();
        let dict = b"{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, ), }";
        want.extend_from_slice(dict);
        want.resize(128 - 1, b' ');
        want.push(b'\n');
        for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(bytes, want);
        // f8 vectors and Fortran order, as numpy wrote them, read back as numpy stored them.
        let y = read_vector_f64(&data("krr_small_y.npy")).unwrap();
        assert_eq!(y.len(), 200);
        let (m, order) = read::<f64>(&data("krr_small_y.npy"), &[200]).unwrap();
        assert_eq!((m, order), (y, Order::C));
    }

    #[test]
    fn errors_name_the_file_and_what_was_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npy");
        let err = |e: Error| {
            let s = e.to_string();
            assert!(s.contains("bad.npy"), "{s}");
            s
        };
        write(&p, &[2, 2], &[0.0f64; 4], Order::Fortran).unwrap();
        assert!(err(read::<f64>(&p, &[4]).unwrap_err()).contains("shape [2, 2], expected [4]"));
        assert!(err(read::<f32>(&p, &[2, 2]).unwrap_err()).contains("dtype <f8, expected <f4"));
        assert!(err(read_f32_2d(&p).unwrap_err()).contains("Fortran order"));
        assert!(err(read_vector_f64(&p).unwrap_err()).contains("expected a vector"));
        write(&p, &[4], &[0.0f64; 4], Order::C).unwrap();
        for e in [
            read_f32_2d(&p).unwrap_err(),
            read_matrix_f32(&p).unwrap_err(),
        ] {
            assert!(err(e).contains("shape [4], expected a 2-D (frames, features) matrix"));
        }
        std::fs::write(&p, b"not numpy").unwrap();
        assert!(err(read_f32_2d(&p).unwrap_err()).contains("not a .npy file"));
        let e = write(&p, &[3], &[0.0f32; 2], Order::C).unwrap_err();
        assert!(err(e).contains("2 values for an array of shape [3]"));
        // A crafted header: a shape whose size overflows, or more data than the file holds.
        for (shape, want) in [
            ("(4294967296, 4294967296, 8)", "too large"),
            ("(1000000, 2646)", "needs 10584000000 bytes"),
        ] {
            let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            let mut header = dict.into_bytes();
            while (10 + header.len() + 1) % 64 != 0 {
                header.push(b' ');
            }
            header.push(b'\n');
            let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
            bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
            bytes.extend_from_slice(&header);
            bytes.extend_from_slice(&[0u8; 16]);
            std::fs::write(&p, &bytes).unwrap();
            let e = read_matrix_f32(&p).unwrap_err();
            assert!(err(e).contains(want), "{shape}");
            let e = read_vector_f64(&p).unwrap_err();
            assert!(err(e).contains(want), "{shape}");
        }
    }
}
