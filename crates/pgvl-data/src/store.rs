//! safetensors files: a streaming writer (no second copy of a large image tensor in memory) and
//! a validating reader.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::{DataError, Result};

/// The element types pgvl stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Dtype {
    /// 64-bit signed integer.
    I64,
    /// 32-bit float.
    F32,
    /// Unsigned byte.
    U8,
}

impl Dtype {
    /// The safetensors name of the type.
    pub fn name(self) -> &'static str {
        match self {
            Self::I64 => "I64",
            Self::F32 => "F32",
            Self::U8 => "U8",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Self::I64 => 8,
            Self::F32 => 4,
            Self::U8 => 1,
        }
    }
}

/// A borrowed tensor to write.
#[derive(Debug, Clone, Copy)]
pub enum TensorRef<'a> {
    /// f32 elements.
    F32(&'a [f32]),
    /// i64 elements.
    I64(&'a [i64]),
    /// u8 elements.
    U8(&'a [u8]),
}

impl TensorRef<'_> {
    fn dtype(&self) -> Dtype {
        match self {
            Self::F32(_) => Dtype::F32,
            Self::I64(_) => Dtype::I64,
            Self::U8(_) => Dtype::U8,
        }
    }

    fn len(&self) -> usize {
        match self {
            Self::F32(v) => v.len(),
            Self::I64(v) => v.len(),
            Self::U8(v) => v.len(),
        }
    }

    fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        match self {
            Self::U8(v) => w.write_all(v),
            Self::F32(v) => v.iter().try_for_each(|e| w.write_all(&e.to_le_bytes())),
            Self::I64(v) => v.iter().try_for_each(|e| w.write_all(&e.to_le_bytes())),
        }
    }
}

/// Writes `tensors` (name, shape, data) and `metadata` to `path` as a safetensors file,
/// atomically: the bytes go to a temporary file beside `path`, renamed over it when complete.
///
/// The layout is deterministic: tensors ordered by alignment (8-byte types first) then name,
/// so every tensor starts aligned, and the header is padded with spaces to a multiple of 8.
///
/// # Panics
/// If a tensor's shape does not multiply to its length (a programming error).
pub fn write_safetensors(
    path: &Path,
    tensors: &[(&str, Vec<usize>, TensorRef<'_>)],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut order: Vec<_> = tensors.iter().collect();
    order.sort_by(|a, b| (a.2.dtype(), a.0).cmp(&(b.2.dtype(), b.0)));

    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(metadata).expect("string map"));
    let mut offset = 0usize;
    for (name, shape, data) in &order {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "shape of `{name}`");
        let bytes = data.len() * data.dtype().size();
        header.insert(
            (*name).to_string(),
            serde_json::json!({
                "dtype": data.dtype().name(),
                "shape": shape,
                "data_offsets": [offset, offset + bytes],
            }),
        );
        offset += bytes;
    }
    let mut header = serde_json::to_string(&header).expect("json");
    while !header.len().is_multiple_of(8) {
        header.push(' ');
    }

    let tmp = temporary_path(path);
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        w.write_all(&(header.len() as u64).to_le_bytes())?;
        w.write_all(header.as_bytes())?;
        for (_, _, data) in &order {
            data.write_to(&mut w)?;
        }
        w.flush()?;
        drop(w);
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        DataError::Io { path: path.to_path_buf(), source }
    })
}

/// A hidden temporary name in the same folder as `path`, so that the final rename is atomic.
pub(crate) fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// One tensor's entry in a file's header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    /// The tensor's name.
    pub name: String,
    /// The safetensors dtype name (`F32`, `I64`, `U8`, or any other the file holds).
    pub dtype: String,
    /// The shape.
    pub shape: Vec<usize>,
    /// Byte range of the data within the file.
    range: (usize, usize),
}

/// A safetensors file read into memory and validated (header, offsets, total length).
#[derive(Debug)]
pub struct SafetensorsFile {
    path: PathBuf,
    bytes: Vec<u8>,
    tensors: Vec<TensorInfo>,
    metadata: BTreeMap<String, String>,
}

impl SafetensorsFile {
    /// Reads and validates `path`.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = crate::read_file(path).map_err(DataError::io(path))?;
        let (header_len, meta) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| DataError::NotSafetensors { path: path.to_path_buf(), reason: describe(&e) })?;
        let start = 8 + header_len;
        let mut tensors: Vec<TensorInfo> = meta
            .tensors()
            .into_iter()
            .map(|(name, info)| TensorInfo {
                name,
                dtype: format!("{:?}", info.dtype),
                shape: info.shape.clone(),
                range: (start + info.data_offsets.0, start + info.data_offsets.1),
            })
            .collect();
        tensors.sort_by(|a, b| a.name.cmp(&b.name));
        let metadata = meta.metadata().clone().unwrap_or_default().into_iter().collect();
        Ok(Self { path: path.to_path_buf(), bytes, tensors, metadata })
    }

    /// The `__metadata__` map of the file at `path`, read from its header alone (the tensors
    /// are neither read nor checked: [`SafetensorsFile::open`] does that).
    pub fn read_metadata(path: &Path) -> Result<BTreeMap<String, String>> {
        use std::io::Read;
        /// safetensors' own limit on a header.
        const MAX_HEADER: u64 = 100_000_000;
        let bad = |reason: String| DataError::NotSafetensors { path: path.to_path_buf(), reason };
        let mut f = std::fs::File::open(path).map_err(DataError::io(path))?;
        let mut len = [0u8; 8];
        f.read_exact(&mut len).map_err(|e| bad(format!("no 8-byte header length ({e})")))?;
        let n = u64::from_le_bytes(len);
        if n > MAX_HEADER {
            return Err(bad(format!("a header of {n} bytes, over the {MAX_HEADER} allowed")));
        }
        let mut header = vec![0u8; n as usize];
        f.read_exact(&mut header).map_err(|e| bad(format!("a header shorter than its {n} bytes ({e})")))?;
        let json: serde_json::Value =
            serde_json::from_slice(&header).map_err(|e| bad(format!("a header that is not JSON ({e})")))?;
        let mut out = BTreeMap::new();
        if let Some(meta) = json.get("__metadata__").and_then(serde_json::Value::as_object) {
            for (k, v) in meta {
                let v = v.as_str().ok_or_else(|| bad(format!("metadata `{k}` is not a string")))?;
                out.insert(k.clone(), v.to_string());
            }
        }
        Ok(out)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's size in bytes.
    pub fn len_bytes(&self) -> usize {
        self.bytes.len()
    }

    /// Every tensor's header entry, sorted by name.
    pub fn tensors(&self) -> &[TensorInfo] {
        &self.tensors
    }

    /// The `__metadata__` map.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// A metadata entry, or an error naming the key.
    pub fn meta(&self, key: &str) -> Result<&str> {
        self.metadata.get(key).map(String::as_str).ok_or_else(|| DataError::BadMetadata {
            path: self.path.clone(),
            key: key.into(),
            reason: "missing".into(),
        })
    }

    /// The header entry of tensor `name`, if present.
    pub fn info(&self, name: &str) -> Option<&TensorInfo> {
        self.tensors.iter().find(|t| t.name == name)
    }

    fn checked(&self, name: &str, dtype: Dtype) -> Result<(&TensorInfo, &[u8])> {
        let info = self
            .info(name)
            .ok_or_else(|| DataError::MissingTensor { path: self.path.clone(), name: name.into() })?;
        if info.dtype != dtype.name() {
            return Err(DataError::BadTensor {
                path: self.path.clone(),
                name: name.into(),
                expected: format!("dtype {}", dtype.name()),
                found: format!("dtype {}", info.dtype),
            });
        }
        Ok((info, &self.bytes[info.range.0..info.range.1]))
    }

    /// Tensor `name` as f32 values with its shape.
    pub fn f32(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let (info, raw) = self.checked(name, Dtype::F32)?;
        let v = raw.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        Ok((info.shape.clone(), v))
    }

    /// Tensor `name` as i64 values with its shape.
    pub fn i64(&self, name: &str) -> Result<(Vec<usize>, Vec<i64>)> {
        let (info, raw) = self.checked(name, Dtype::I64)?;
        let v = raw.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect();
        Ok((info.shape.clone(), v))
    }

    /// Tensor `name` as u8 values (borrowed) with its shape.
    pub fn u8(&self, name: &str) -> Result<(Vec<usize>, &[u8])> {
        let (info, raw) = self.checked(name, Dtype::U8)?;
        Ok((info.shape.clone(), raw))
    }

    /// The raw little-endian bytes of any tensor, for summaries of types pgvl does not write.
    pub fn raw(&self, info: &TensorInfo) -> &[u8] {
        &self.bytes[info.range.0..info.range.1]
    }
}

fn describe(e: &safetensors::SafeTensorError) -> String {
    use safetensors::SafeTensorError as E;
    match e {
        E::HeaderTooSmall => "shorter than the 8-byte header length".into(),
        E::InvalidHeaderLength => "header length points past the end of the file".into(),
        E::MetadataIncompleteBuffer => {
            "file length does not match the tensors in its header (truncated?)".into()
        }
        E::InvalidHeaderDeserialization(j) => format!("header is not the expected JSON: {j}"),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncation() {
        let dir = std::env::temp_dir().join(format!("pgvl-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.safetensors");
        let meta = BTreeMap::from([("split".to_string(), "plan".to_string())]);
        let x = [1.5f32, -2.0, 3.25, 0.0];
        let idx = [7i64, -1];
        let img = [0u8, 127, 255];
        write_safetensors(
            &path,
            &[
                ("x", vec![2, 2], TensorRef::F32(&x)),
                ("image", vec![1, 3], TensorRef::U8(&img)),
                ("idx", vec![2], TensorRef::I64(&idx)),
            ],
            &meta,
        )
        .unwrap();
        let f = SafetensorsFile::open(&path).unwrap();
        assert_eq!(f.f32("x").unwrap(), (vec![2, 2], x.to_vec()));
        assert_eq!(f.i64("idx").unwrap(), (vec![2], idx.to_vec()));
        assert_eq!(f.u8("image").unwrap().1, &img);
        assert_eq!(f.meta("split").unwrap(), "plan");
        assert!(matches!(f.f32("image"), Err(DataError::BadTensor { .. })));
        assert!(matches!(f.f32("nope"), Err(DataError::MissingTensor { .. })));
        assert_eq!(&SafetensorsFile::read_metadata(&path).unwrap(), f.metadata(), "the header's metadata");

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let e = SafetensorsFile::open(&path).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        // The header alone is whole: its metadata still reads.
        assert_eq!(SafetensorsFile::read_metadata(&path).unwrap(), meta);
        std::fs::write(&path, b"hello").unwrap();
        assert!(matches!(SafetensorsFile::open(&path), Err(DataError::NotSafetensors { .. })));
        assert!(matches!(SafetensorsFile::read_metadata(&path), Err(DataError::NotSafetensors { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
