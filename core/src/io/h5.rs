//! Shared HDF5 reading helpers: open with clear errors, read numeric datasets of any
//! accepted dtype, flags stored as bool / integers / floats, and string or number attributes.

use std::path::Path;

use hdf5::types::{FixedAscii, FloatSize, TypeDescriptor, VarLenAscii, VarLenUnicode};
use hdf5::{Dataset, File, Group, Location};

use super::error::{ReadError, ReadResult};
use crate::data::store::Matrix;

/// HDF5's format signature; the superblock sits at offset 0, 512, 1024, 2048…
const SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// True when `path` starts with an HDF5 superblock at one of the usual offsets.
pub fn looks_like_hdf5(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    for off in [0u64, 512, 1024, 2048] {
        let mut b = [0u8; 8];
        if f.seek(SeekFrom::Start(off)).is_ok() && f.read_exact(&mut b).is_ok() && &b == SIGNATURE {
            return true;
        }
    }
    false
}

/// Opens an HDF5 file read-only, turning the common failures into named errors.
pub fn open(path: &Path) -> ReadResult<File> {
    let meta = std::fs::metadata(path).map_err(|e| ReadError::Open {
        path: path.to_path_buf(),
        reason: e.to_string(),
        hint: "check the path".into(),
    })?;
    if meta.len() == 0 {
        return Err(ReadError::Empty {
            path: path.to_path_buf(),
        });
    }
    if !looks_like_hdf5(path) {
        return Err(ReadError::Open {
            path: path.to_path_buf(),
            reason: "not an HDF5 file (no HDF5 signature)".into(),
            hint: "D4RL and robomimic datasets are .hdf5 files; check that this is one and that it was not saved as an HTML error page".into(),
        });
    }
    // Read without HDF5's file lock: uapa only reads here, and a lock inherited by a child
    // process that was spawned while another thread had the file open (HDF5 does not set
    // O_CLOEXEC) would otherwise make this open fail with EAGAIN. If this process already
    // has the file open with locking (HDF5 then refuses other flags), open it as it is.
    let unlocked = hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path);
    unlocked.or_else(|first| hdf5::File::open(path).map_err(|_| first)).map_err(|e| ReadError::Open {
        path: path.to_path_buf(),
        reason: format!("the HDF5 library refused it ({e})"),
        hint: "the file is probably truncated or corrupt: compare its size with the published one and download it again".into(),
    })
}

/// Human-readable dtype name, as h5py would print it.
pub fn dtype_name(d: &TypeDescriptor) -> String {
    match d {
        TypeDescriptor::Integer(s) => format!("int{}", 8 * *s as usize),
        TypeDescriptor::Unsigned(s) => format!("uint{}", 8 * *s as usize),
        TypeDescriptor::Float(FloatSize::U4) => "float32".into(),
        TypeDescriptor::Float(FloatSize::U8) => "float64".into(),
        TypeDescriptor::Boolean => "bool".into(),
        TypeDescriptor::VarLenUnicode | TypeDescriptor::VarLenAscii => {
            "str (variable length)".into()
        }
        TypeDescriptor::FixedAscii(n) | TypeDescriptor::FixedUnicode(n) => format!("bytes{n}"),
        other => format!("{other}"),
    }
}

/// Opens dataset `key` of `group`, or a [`ReadError::MissingKey`] listing what is there.
pub fn dataset(path: &Path, group: &Group, key: &str, hint: &str) -> ReadResult<Dataset> {
    if !group.link_exists(key) {
        let found = group.member_names().ok().map(|m| m.join(", "));
        return Err(ReadError::MissingKey {
            path: path.to_path_buf(),
            key: full_key(group, key),
            found,
            hint: hint.to_string(),
        });
    }
    group
        .dataset(key)
        .map_err(|e| ReadError::hdf5(path, &full_key(group, key), e))
}

/// `group.name()/key` without a doubled slash.
pub fn full_key(group: &Group, key: &str) -> String {
    let g = group.name();
    if g == "/" || g.is_empty() {
        key.to_string()
    } else {
        format!("{}/{key}", g.trim_start_matches('/'))
    }
}

fn descriptor(path: &Path, ds: &Dataset) -> ReadResult<TypeDescriptor> {
    ds.dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| ReadError::hdf5(path, &ds.name(), e))
}

fn key_of(ds: &Dataset) -> String {
    ds.name().trim_start_matches('/').to_string()
}

fn shape_str(s: &[usize]) -> String {
    let inner: Vec<String> = s.iter().map(|d| d.to_string()).collect();
    if inner.len() == 1 {
        format!("({},)", inner[0])
    } else {
        format!("({})", inner.join(", "))
    }
}

/// Largest ratio of a dataset's decoded size to the bytes it occupies in the file. Deflate,
/// HDF5's usual filter, cannot exceed ~1032:1, so a dataset declaring more is a
/// decompression bomb (or its chunks are not stored at all, and reading would fill memory
/// with fill values).
const MAX_EXPANSION: u64 = 1100;

/// Decoded sizes up to this many bytes pass whatever their storage (small fill-value
/// datasets, all-zero flag columns of a million rows).
const SMALL_BYTES: u64 = 16 << 20;

/// The most bytes the datasets of the file at `path` may decode to in all, by the same
/// rule as one dataset: [`MAX_EXPANSION`] times the file's size, at least [`SMALL_BYTES`].
pub fn decode_budget(path: &Path) -> u64 {
    let len = std::fs::metadata(path).map_or(0, |m| m.len());
    len.saturating_mul(MAX_EXPANSION).max(SMALL_BYTES)
}

/// Refuses a read whose parts so far (up to `key`) decode to more than `budget` bytes.
pub fn within_budget(path: &Path, key: &str, bytes: u64, budget: u64) -> ReadResult<()> {
    if bytes <= budget {
        return Ok(());
    }
    Err(ReadError::Value {
        path: path.to_path_buf(),
        key: key.to_string(),
        detail: format!(
            "the data up to here decode to {bytes} bytes, more than {budget} for a file of this size"
        ),
        hint: "the file is corrupt or crafted (parts sharing their stored data?)".into(),
    })
}

/// Element count of `c` after checking that reading it cannot exhaust memory: the shape's
/// product must fit, and the decoded bytes (at `elem` bytes each, as they will be held in
/// memory, or the file's element size if larger) must not exceed [`MAX_EXPANSION`] times the stored bytes (or [`SMALL_BYTES`]).
fn checked_size(path: &Path, key: &str, c: &hdf5::Container, elem: usize) -> ReadResult<usize> {
    let shape = c.shape();
    let bomb = |detail: String| ReadError::Value {
        path: path.to_path_buf(),
        key: key.to_string(),
        detail,
        hint: "the file is corrupt or crafted; a real dataset's values are stored in the file"
            .into(),
    };
    let n = shape
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64))
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| {
            bomb(format!(
                "shape {} has more elements than memory can hold",
                shape_str(&shape)
            ))
        })?;
    // libhdf5 converts through a buffer of the file's element size, which a damaged type
    // can make far larger than the memory type (a 4 GB "fixed-length string").
    let elem = c.dtype().map_or(elem, |t| t.size().max(elem));
    let bytes = (n as u64).saturating_mul(elem as u64);
    // A damaged layout message can claim any storage size: what is stored is at most the
    // file (external-file datasets aside, which uapa's formats do not use).
    let stored = c
        .storage_size()
        .min(std::fs::metadata(path).map_or(0, |m| m.len()));
    if bytes > SMALL_BYTES && bytes / MAX_EXPANSION > stored {
        return Err(bomb(format!(
            "shape {} decodes to {bytes} bytes from {stored} stored (more than {MAX_EXPANSION}:1)",
            shape_str(&shape)
        )));
    }
    Ok(n)
}

/// Reads every value of `c` as `T` once [`checked_size`] allows it.
fn read_checked<T: hdf5::H5Type>(
    path: &Path,
    key: &str,
    c: &hdf5::Container,
) -> ReadResult<Vec<T>> {
    checked_size(path, key, c, std::mem::size_of::<T>())?;
    c.read_raw::<T>().map_err(|e| ReadError::hdf5(path, key, e))
}

/// Reads a float dataset (f32 or f64) as `f64` values with its shape.
pub fn read_floats(path: &Path, ds: &Dataset) -> ReadResult<(Vec<usize>, Vec<f64>)> {
    let v = match read_floats_native(path, ds)? {
        Floats::F32(v) => v.into_iter().map(f64::from).collect(),
        Floats::F64(v) => v,
    };
    Ok((ds.shape(), v))
}

/// A float dataset's values in its own precision.
enum Floats {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

fn read_floats_native(path: &Path, ds: &Dataset) -> ReadResult<Floats> {
    let key = key_of(ds);
    match descriptor(path, ds)? {
        TypeDescriptor::Float(FloatSize::U4) => Ok(Floats::F32(read_checked(path, &key, ds)?)),
        TypeDescriptor::Float(FloatSize::U8) => Ok(Floats::F64(read_checked(path, &key, ds)?)),
        other => Err(ReadError::Dtype {
            path: path.to_path_buf(),
            key: key_of(ds),
            expected: "float32 or float64".into(),
            found: dtype_name(&other),
        }),
    }
}

/// f32 values of a float dataset; f32 data are taken as they are (no f64 round trip: a
/// 1 M-row D4RL file loads ~2× faster).
fn read_f32(path: &Path, ds: &Dataset) -> ReadResult<Vec<f32>> {
    let err = |e| ReadError::hdf5(path, &key_of(ds), e);
    match descriptor(path, ds)? {
        TypeDescriptor::Float(FloatSize::U4) => {
            let mut v = large_zeroed(checked_size(path, &key_of(ds), ds, 4)?);
            ds.read_into_raw(&mut v).map_err(err)?;
            Ok(v)
        }
        _ => Ok(match read_floats_native(path, ds)? {
            Floats::F32(v) => v,
            Floats::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        }),
    }
}

/// A zeroed buffer of `n` values whose pages the kernel may back with transparent huge
/// pages. A fresh large allocation is demand-zero memory, so reading a 1 M-row dataset into
/// it spends about as long in page faults (one per 4 KiB) as in copying; with 2 MiB pages
/// the faults all but vanish (numpy asks for the same on its large arrays).
fn large_zeroed<T: Clone + Default>(n: usize) -> Vec<T> {
    let v = vec![T::default(); n];
    let bytes = n * std::mem::size_of::<T>();
    #[cfg(target_os = "linux")]
    if bytes >= 4 << 20 {
        const PAGE: usize = 4096;
        let start = v.as_ptr() as usize;
        let aligned = start.div_ceil(PAGE) * PAGE;
        let len = (start + bytes).saturating_sub(aligned) / PAGE * PAGE;
        // SAFETY: madvise only hints at how to back the pages of [aligned, aligned + len),
        // which lie inside `v`'s allocation; it changes no contents, and a failure (e.g.
        // transparent huge pages disabled) only means the hint is ignored.
        unsafe {
            libc::madvise(aligned as *mut libc::c_void, len, libc::MADV_HUGEPAGE);
        }
    }
    v
}

/// Reads a 2-D float dataset as an `f32` matrix with exactly `rows` rows when given.
pub fn read_matrix_f32(path: &Path, ds: &Dataset, rows: Option<usize>) -> ReadResult<Matrix<f32>> {
    let (r, c) = matrix_shape(path, ds, rows)?;
    Ok(Matrix {
        rows: r,
        cols: c,
        data: read_f32(path, ds)?,
    })
}

/// Reads a 2-D float dataset as an `f64` matrix with exactly `rows` rows when given.
/// A 1-D dataset is read as one column.
pub fn read_matrix_f64(path: &Path, ds: &Dataset, rows: Option<usize>) -> ReadResult<Matrix<f64>> {
    let (r, c) = matrix_shape(path, ds, rows)?;
    let (_, v) = read_floats(path, ds)?;
    Ok(Matrix {
        rows: r,
        cols: c,
        data: v,
    })
}

/// (rows, columns) of a 1-D or 2-D dataset, checked against `rows` when given.
fn matrix_shape(path: &Path, ds: &Dataset, rows: Option<usize>) -> ReadResult<(usize, usize)> {
    let shape = ds.shape();
    let (r, c) = match shape.as_slice() {
        [r, c] => (*r, *c),
        [r] => (*r, 1),
        _ => {
            return Err(ReadError::Shape {
                path: path.to_path_buf(),
                key: key_of(ds),
                expected: expect_rows(rows, "dim"),
                found: shape_str(&shape),
            })
        }
    };
    check_rows(path, ds, rows, r, &shape, "dim")?;
    Ok((r, c))
}

fn expect_rows(rows: Option<usize>, second: &str) -> String {
    match rows {
        Some(n) => format!("(N, {second}) with N = {n}"),
        None => format!("(N, {second})"),
    }
}

fn check_rows(
    path: &Path,
    ds: &Dataset,
    rows: Option<usize>,
    r: usize,
    shape: &[usize],
    second: &str,
) -> ReadResult<()> {
    match rows {
        Some(n) if n != r => Err(ReadError::Shape {
            path: path.to_path_buf(),
            key: key_of(ds),
            expected: expect_rows(rows, second),
            found: shape_str(shape),
        }),
        _ => Ok(()),
    }
}

/// Reads a per-row float column stored as `(N,)` or `(N, 1)`.
pub fn read_column_f32(path: &Path, ds: &Dataset, rows: Option<usize>) -> ReadResult<Vec<f32>> {
    let shape = ds.shape();
    let r = column_rows(path, ds, &shape, rows)?;
    let v = read_f32(path, ds)?;
    debug_assert_eq!(v.len(), r);
    Ok(v)
}

fn column_rows(
    path: &Path,
    ds: &Dataset,
    shape: &[usize],
    rows: Option<usize>,
) -> ReadResult<usize> {
    let r = match shape {
        [r] | [r, 1] => *r,
        _ => {
            return Err(ReadError::Shape {
                path: path.to_path_buf(),
                key: key_of(ds),
                expected: match rows {
                    Some(n) => format!("(N,) or (N, 1) with N = {n}"),
                    None => "(N,) or (N, 1)".into(),
                },
                found: shape_str(shape),
            })
        }
    };
    if let Some(n) = rows {
        if n != r {
            return Err(ReadError::Shape {
                path: path.to_path_buf(),
                key: key_of(ds),
                expected: format!("(N,) or (N, 1) with N = {n}"),
                found: shape_str(shape),
            });
        }
    }
    Ok(r)
}

/// Reads a per-row flag column: bool, any integer or float type, values 0 or 1 only.
pub fn read_flags(path: &Path, ds: &Dataset, rows: Option<usize>) -> ReadResult<Vec<bool>> {
    let shape = ds.shape();
    column_rows(path, ds, &shape, rows)?;
    let d = descriptor(path, ds)?;
    let key = key_of(ds);
    let as_f64: Vec<f64> = match d {
        TypeDescriptor::Boolean => return read_checked::<bool>(path, &key, ds),
        TypeDescriptor::Integer(_) => read_checked::<i64>(path, &key, ds)?
            .into_iter()
            .map(|x| x as f64)
            .collect(),
        TypeDescriptor::Unsigned(_) => read_checked::<u64>(path, &key, ds)?
            .into_iter()
            .map(|x| x as f64)
            .collect(),
        TypeDescriptor::Float(_) => read_floats(path, ds)?.1,
        other => {
            return Err(ReadError::Dtype {
                path: path.to_path_buf(),
                key: key_of(ds),
                expected: "bool, an integer type or a float type holding 0/1".into(),
                found: dtype_name(&other),
            })
        }
    };
    as_f64
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            if x == 0.0 {
                Ok(false)
            } else if x == 1.0 {
                Ok(true)
            } else {
                Err(ReadError::Value {
                    path: path.to_path_buf(),
                    key: key_of(ds),
                    detail: format!("row {i} holds {x}, a flag must be 0 or 1"),
                    hint: "this column is not a done/terminal flag".into(),
                })
            }
        })
        .collect()
}

/// Reads a scalar dataset or attribute as text: strings as they are, numbers formatted.
pub fn scalar_text(path: &Path, key: &str, c: &hdf5::Container) -> ReadResult<String> {
    let d = c
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| ReadError::hdf5(path, key, e))?;
    let err = |e| ReadError::hdf5(path, key, e);
    // A null dataspace (no elements at all) has an empty shape like a scalar.
    let n = checked_size(path, key, c, 1)?;
    let shape = c.shape();
    let null = !c.is_scalar() && shape.is_empty();
    if n != 1 || null {
        return Err(ReadError::Shape {
            path: path.to_path_buf(),
            key: key.to_string(),
            expected: "a scalar".into(),
            found: if null {
                "no value (a null dataspace)".into()
            } else {
                shape_str(&shape)
            },
        });
    }
    fn first<T>(path: &Path, key: &str, v: Vec<T>) -> ReadResult<T> {
        v.into_iter().next().ok_or_else(|| ReadError::Shape {
            path: path.to_path_buf(),
            key: key.to_string(),
            expected: "a scalar".into(),
            found: "no value".into(),
        })
    }
    Ok(match d {
        TypeDescriptor::VarLenUnicode => {
            lossy(first(path, key, c.read_raw::<VarLenUnicode>().map_err(err)?)?.as_bytes())
        }
        TypeDescriptor::VarLenAscii => {
            lossy(first(path, key, c.read_raw::<VarLenAscii>().map_err(err)?)?.as_bytes())
        }
        TypeDescriptor::FixedAscii(_) | TypeDescriptor::FixedUnicode(_) => {
            let raw = c.read_raw::<u8>();
            match raw {
                Ok(b) => String::from_utf8_lossy(&b)
                    .trim_end_matches('\0')
                    .to_string(),
                Err(_) => fixed_string(c).map_err(err)?,
            }
        }
        TypeDescriptor::Integer(_) => {
            first(path, key, c.read_raw::<i64>().map_err(err)?)?.to_string()
        }
        TypeDescriptor::Unsigned(_) => {
            first(path, key, c.read_raw::<u64>().map_err(err)?)?.to_string()
        }
        TypeDescriptor::Float(_) => {
            first(path, key, c.read_raw::<f64>().map_err(err)?)?.to_string()
        }
        TypeDescriptor::Boolean => {
            first(path, key, c.read_raw::<bool>().map_err(err)?)?.to_string()
        }
        other => format!("<{}>", dtype_name(&other)),
    })
}

fn fixed_string(c: &hdf5::Container) -> hdf5::Result<String> {
    let v = c.read_raw::<FixedAscii<1024>>()?;
    Ok(v.first().map(fixed_text).unwrap_or_default())
}

/// The text of a fixed-length string as read. Not `FixedAscii::as_str` (nor the `Display`
/// of the variable-length types): they take the bytes as UTF-8 unchecked, and a damaged
/// file's are not even ASCII (fuzzing found a panic in debug builds, undefined behaviour in
/// release ones). Invalid bytes become U+FFFD.
fn fixed_text<const N: usize>(s: &FixedAscii<N>) -> String {
    lossy(s.as_bytes()).trim_end_matches('\0').to_string()
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Reads attribute `name` of `loc` as text, `None` when absent.
pub fn attr_text(path: &Path, loc: &Location, name: &str) -> ReadResult<Option<String>> {
    let names = loc
        .attr_names()
        .map_err(|e| ReadError::hdf5(path, name, e))?;
    if !names.iter().any(|n| n == name) {
        return Ok(None);
    }
    let key = format!("{}@{name}", loc.name().trim_start_matches('/'));
    let a = loc.attr(name).map_err(|e| ReadError::hdf5(path, &key, e))?;
    scalar_text(path, &key, &a).map(Some)
}

/// Reads integer attribute `name`, `None` when absent.
pub fn attr_int(path: &Path, loc: &Location, name: &str) -> ReadResult<Option<i64>> {
    match attr_text(path, loc, name)? {
        None => Ok(None),
        Some(t) => t.parse::<i64>().map(Some).map_err(|_| ReadError::Value {
            path: path.to_path_buf(),
            key: format!("{}@{name}", loc.name().trim_start_matches('/')),
            detail: format!("expected an integer, found {t:?}"),
            hint: "the attribute is not a count".into(),
        }),
    }
}

/// Reads a 1-D dataset of strings (fixed-length byte strings as h5py writes `dtype="S"`, or
/// variable-length strings).
pub fn read_strings(path: &Path, ds: &Dataset) -> ReadResult<Vec<String>> {
    let d = descriptor(path, ds)?;
    let err = |e| ReadError::hdf5(path, &key_of(ds), e);
    checked_size(path, &key_of(ds), ds, 256)?;
    Ok(match d {
        TypeDescriptor::FixedAscii(_) | TypeDescriptor::FixedUnicode(_) => ds
            .read_raw::<FixedAscii<256>>()
            .map_err(err)?
            .iter()
            .map(fixed_text)
            .collect(),
        TypeDescriptor::VarLenUnicode => ds
            .read_raw::<VarLenUnicode>()
            .map_err(err)?
            .iter()
            .map(|s| lossy(s.as_bytes()))
            .collect(),
        TypeDescriptor::VarLenAscii => ds
            .read_raw::<VarLenAscii>()
            .map_err(err)?
            .iter()
            .map(|s| lossy(s.as_bytes()))
            .collect(),
        other => {
            return Err(ReadError::Dtype {
                path: path.to_path_buf(),
                key: key_of(ds),
                expected: "strings".into(),
                found: dtype_name(&other),
            })
        }
    })
}
