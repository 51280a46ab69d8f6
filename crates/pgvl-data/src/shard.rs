//! Sharded generation: shard `I` of `N` holds a contiguous block of each split's episodes (and
//! autoencoder images), generated with the same per-episode seeds as an unsharded run;
//! [`merge_shards`] joins the blocks into files byte-identical to [`crate::generate_all`]'s.
//!
//! A shard's split files carry `shard` = `"I/N"` and `shard_first` (the first episode or image
//! it holds) in their metadata, and `episodes`/`images`/`steps` of the shard alone; dataset
//! readers refuse them until they are merged.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::split::Split;
use crate::store::{SafetensorsFile, TensorRef, write_safetensors};
use crate::{DataError, Result};

/// Shard `index` of `count` (`0 <= index < count`), written `I/N` on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, from 0.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

/// The most shards a run may be split into.
pub const MAX_SHARDS: usize = 1_000_000;

impl Shard {
    /// The whole dataset: one shard of one.
    pub const WHOLE: Self = Self { index: 0, count: 1 };

    /// Parses `I/N` (0-based `I`, as Slurm's `SLURM_ARRAY_TASK_ID` with `--array=0-(N-1)` and
    /// Kubernetes' `JOB_COMPLETION_INDEX` count), or says what was expected.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let expected = || format!("`{text}`: expected I/N with 0 <= I < N <= {MAX_SHARDS}, e.g. 0/4");
        let (i, n) = text.split_once('/').ok_or_else(expected)?;
        let (index, count): (usize, usize) =
            (i.trim().parse().map_err(|_| expected())?, n.trim().parse().map_err(|_| expected())?);
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(expected());
        }
        Ok(Self { index, count })
    }

    /// Whether this is a part of a sharded run (more than one shard).
    pub fn is_part(self) -> bool {
        self.count > 1
    }

    /// This shard's block of `0..total`: `[I·total/N, (I+1)·total/N)`.
    pub fn range(self, total: usize) -> std::ops::Range<usize> {
        let at = |i: usize| (i as u128 * total as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }

    /// Records the shard in a split file's metadata (nothing for [`Shard::WHOLE`]).
    pub(crate) fn annotate(self, meta: &mut BTreeMap<String, String>) {
        if self.is_part() {
            meta.insert(SHARD.into(), format!("{}/{}", self.index, self.count));
        }
    }

    /// Records the shard's first episode or image.
    pub(crate) fn annotate_first(self, meta: &mut BTreeMap<String, String>, first: usize) {
        if self.is_part() {
            meta.insert(SHARD_FIRST.into(), first.to_string());
        }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Metadata key of a shard's `I/N`.
pub const SHARD: &str = "shard";
/// Metadata key of a shard's first episode or image.
const SHARD_FIRST: &str = "shard_first";
/// Metadata keys that describe one shard and are recomputed by the merge.
const PER_SHARD: [&str; 7] =
    [SHARD, SHARD_FIRST, "episodes", "images", "steps", "expert_collision_steps", "expert_redraws"];

/// One split [`merge_shards`] wrote.
#[derive(Debug, Clone)]
pub struct MergedSplit {
    /// The split.
    pub split: Split,
    /// Its file.
    pub path: PathBuf,
    /// Its episodes (0 for the autoencoder's images).
    pub episodes: usize,
    /// Its steps, or images for the autoencoder split.
    pub rows: usize,
}

/// What [`merge_shards`] wrote.
#[derive(Debug, Clone)]
pub struct MergeReport {
    /// Every split, in [`Split::ALL`] order.
    pub splits: Vec<MergedSplit>,
}

fn bad_tensor(file: &SafetensorsFile, name: &str, expected: String, found: String) -> DataError {
    DataError::BadTensor { path: file.path().to_path_buf(), name: name.into(), expected, found }
}

/// The shape of tensor `name`, which must have `dims` dimensions; `rows` and `tail` (where given)
/// must match.
fn shape_of(
    file: &SafetensorsFile,
    name: &str,
    dims: usize,
    rows: Option<usize>,
    tail: Option<&[usize]>,
) -> Result<Vec<usize>> {
    let info = file
        .info(name)
        .ok_or_else(|| DataError::MissingTensor { path: file.path().to_path_buf(), name: name.into() })?;
    let s = info.shape.clone();
    let ok = s.len() == dims && rows.is_none_or(|r| s[0] == r) && tail.is_none_or(|t| s[1..] == *t);
    if !ok {
        let mut expected = format!("{dims} dimensions");
        if let Some(r) = rows {
            expected += &format!(", {r} rows");
        }
        if let Some(t) = tail {
            expected += &format!(", then {t:?} (as the other shards)");
        }
        return Err(bad_tensor(file, name, expected, format!("shape {s:?}")));
    }
    Ok(s)
}

fn bad(path: &Path, key: &str, reason: String) -> DataError {
    DataError::BadMetadata { path: path.to_path_buf(), key: key.into(), reason }
}

fn count_meta(file: &SafetensorsFile, key: &str) -> Result<usize> {
    let v = file.meta(key)?;
    v.parse().map_err(|_| bad(file.path(), key, format!("`{v}` is not a count")))
}

/// Joins the shard folders `dirs` (every shard of one sharded `generate`, in any order, each
/// exactly once) into `out` (an existing folder): each split's file is byte-identical to the one
/// an unsharded run writes. Refuses folders that are not shards, shards of different runs or
/// counts, a shard given twice and a missing shard, naming the folder.
pub fn merge_shards(dirs: &[PathBuf], out: &Path) -> Result<MergeReport> {
    let mut report = MergeReport { splits: Vec::new() };
    for split in Split::ALL {
        let mut files: Vec<(Shard, usize, SafetensorsFile)> = Vec::new();
        for dir in dirs {
            let path = dir.join(split.file_name());
            let file = SafetensorsFile::open(&path)?;
            let spec = file.meta(SHARD).map_err(|_| {
                bad(&path, SHARD, "missing: not a shard (made by `pgvl generate ... --shard I/N`)".into())
            })?;
            let shard = Shard::parse(spec).map_err(|e| bad(&path, SHARD, e))?;
            let first = count_meta(&file, SHARD_FIRST)?;
            files.push((shard, first, file));
        }
        files.sort_by_key(|(s, _, _)| s.index);
        let (first_shard, _, head) =
            files.first().ok_or_else(|| bad(out, SHARD, "no shards given".into()))?;
        let count = first_shard.count;
        // Every shard of one run: the same N and the same metadata apart from the shard's own keys.
        let common = |f: &SafetensorsFile| -> BTreeMap<String, String> {
            f.metadata()
                .iter()
                .filter(|(k, _)| !PER_SHARD.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect()
        };
        let base = common(head);
        for (k, (shard, _, file)) in files.iter().enumerate() {
            let own = common(file);
            if let Some(key) = base.keys().chain(own.keys()).find(|key| base.get(*key) != own.get(*key)) {
                return Err(bad(
                    file.path(),
                    key,
                    format!(
                        "{:?}, but {} has {:?}: shards of different runs",
                        own.get(key),
                        head.path().display(),
                        base.get(key)
                    ),
                ));
            }
            if shard.count != count {
                return Err(bad(
                    file.path(),
                    SHARD,
                    format!(
                        "shard {shard}, but {} is shard {first_shard}: shards of different runs",
                        head.path().display()
                    ),
                ));
            }
            if shard.index != k {
                let reason = if k > 0 && files[k - 1].0.index == shard.index {
                    format!("shard {shard} is given twice (also {})", files[k - 1].2.path().display())
                } else {
                    format!("shard {k}/{count} is missing")
                };
                return Err(bad(file.path(), SHARD, reason));
            }
            if let Some((key, v)) = common(file).iter().find(|(key, v)| base.get(*key) != Some(v)) {
                return Err(bad(
                    file.path(),
                    key,
                    format!(
                        "`{v}`, but {} has {:?}: shards of different runs",
                        head.path().display(),
                        base.get(key)
                    ),
                ));
            }
        }
        if files.len() != count {
            let path = files.last().map(|f| f.2.path().to_path_buf()).unwrap_or_default();
            return Err(bad(&path, SHARD, format!("shard {}/{count} is missing", files.len())));
        }
        let path = out.join(split.file_name());
        let mut meta = base;
        let entry = if split == Split::Auto {
            let (mut images, mut total, mut hw) = (Vec::new(), 0usize, None::<Vec<usize>>);
            for (shard, first, file) in &files {
                let s = shape_of(file, "image", 3, Some(count_meta(file, "images")?), hw.as_deref())?;
                check_first(file, *shard, *first, total)?;
                images.extend_from_slice(file.u8("image")?.1);
                total += s[0];
                hw = Some(s[1..].to_vec());
            }
            let hw = hw.unwrap_or_else(|| vec![0, 0]);
            meta.insert("images".into(), total.to_string());
            write_safetensors(&path, &[("image", vec![total, hw[0], hw[1]], TensorRef::U8(&images))], &meta)?;
            MergedSplit { split, path, episodes: 0, rows: total }
        } else {
            merge_episodes(split, &files, &mut meta, &path)?
        };
        report.splits.push(entry);
    }
    Ok(report)
}

/// Errors unless `first` (a shard's recorded first episode or image) is where the shards before
/// it ended.
fn check_first(file: &SafetensorsFile, shard: Shard, first: usize, expected: usize) -> Result<()> {
    if first == expected {
        Ok(())
    } else {
        Err(bad(
            file.path(),
            SHARD_FIRST,
            format!(
                "shard {shard} starts at {first}, the shards before it end at {expected}: overlapping shards"
            ),
        ))
    }
}

fn merge_episodes(
    split: Split,
    files: &[(Shard, usize, SafetensorsFile)],
    meta: &mut BTreeMap<String, String>,
    path: &Path,
) -> Result<MergedSplit> {
    let (mut x, mut u, mut y, mut x_next) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut episode_index, mut frame_index, mut offsets) = (Vec::new(), Vec::new(), vec![0i64]);
    let mut images: Option<(Vec<u8>, [usize; 2])> = None;
    let (mut dims, mut episodes, mut collisions, mut redraws) = (None::<[usize; 3]>, 0usize, 0usize, 0usize);
    let with_images = files.first().is_some_and(|f| f.2.info("image").is_some());
    for (shard, first, file) in files {
        check_first(file, *shard, *first, episodes)?;
        // Every shape checked before anything is joined: a malformed shard is an error naming
        // its file, never a wrong merged file.
        let own_episodes = count_meta(file, "episodes")?;
        let own_offsets = file.i64("episode_offsets")?.1;
        let rows = own_offsets.last().copied().unwrap_or(0);
        if own_offsets.len() != own_episodes + 1
            || own_offsets[0] != 0
            || own_offsets.windows(2).any(|w| w[1] < w[0])
        {
            return Err(bad_tensor(
                file,
                "episode_offsets",
                format!("{} offsets rising from 0 (metadata `episodes` = {own_episodes})", own_episodes + 1),
                format!("{} offsets", own_offsets.len()),
            ));
        }
        let rows = usize::try_from(rows).unwrap_or(usize::MAX);
        let mut own = [0usize; 3];
        for (i, name) in ["x", "u", "y"].into_iter().enumerate() {
            let tail = dims.map(|ds| [ds[i]]);
            own[i] = shape_of(file, name, 2, Some(rows), tail.as_ref().map(|t| &t[..]))?[1];
        }
        shape_of(file, "x_next", 2, Some(rows), Some(&[own[0]]))?;
        shape_of(file, "episode_index", 1, Some(rows), None)?;
        shape_of(file, "frame_index", 1, Some(rows), None)?;
        dims = Some(own);
        if file.info("image").is_some() != with_images {
            return Err(bad_tensor(
                file,
                "image",
                format!("{} as in the first shard", if with_images { "present" } else { "absent" }),
                if with_images { "absent".into() } else { "present".into() },
            ));
        }
        let cols = [file.f32("x")?, file.f32("u")?, file.f32("y")?, file.f32("x_next")?];
        let [cx, cu, cy, cn] = cols;
        x.extend(cx.1);
        u.extend(cu.1);
        y.extend(cy.1);
        x_next.extend(cn.1);
        episode_index.extend(file.i64("episode_index")?.1);
        frame_index.extend(file.i64("frame_index")?.1);
        let base = *offsets.last().unwrap_or(&0);
        offsets.extend(own_offsets.into_iter().skip(1).map(|o| base + o));
        if with_images {
            let tail = images.as_ref().map(|(_, hw)| hw.to_vec());
            let s = shape_of(file, "image", 3, Some(rows), tail.as_deref())?;
            let (buf, _) = images.get_or_insert_with(|| (Vec::new(), [s[1], s[2]]));
            buf.extend_from_slice(file.u8("image")?.1);
        }
        episodes += own_episodes;
        collisions += file
            .meta("expert_collision_steps")
            .map_or(Ok(0), |_| count_meta(file, "expert_collision_steps"))?;
        redraws += file.meta("expert_redraws").map_or(Ok(0), |_| count_meta(file, "expert_redraws"))?;
    }
    let n = episode_index.len();
    meta.insert("episodes".into(), episodes.to_string());
    meta.insert("steps".into(), n.to_string());
    if collisions > 0 {
        meta.insert("expert_collision_steps".into(), collisions.to_string());
    }
    if redraws > 0 {
        meta.insert("expert_redraws".into(), redraws.to_string());
    }
    let [dx, du, dy] = dims.unwrap_or_default();
    let mut tensors = vec![
        ("x", vec![n, dx], TensorRef::F32(&x)),
        ("u", vec![n, du], TensorRef::F32(&u)),
        ("y", vec![n, dy], TensorRef::F32(&y)),
        ("x_next", vec![n, dx], TensorRef::F32(&x_next)),
        ("episode_index", vec![n], TensorRef::I64(&episode_index)),
        ("frame_index", vec![n], TensorRef::I64(&frame_index)),
        ("episode_offsets", vec![episodes + 1], TensorRef::I64(&offsets)),
    ];
    if let Some((buf, [h, w])) = &images {
        tensors.push(("image", vec![n, *h, *w], TensorRef::U8(buf)));
    }
    write_safetensors(path, &tensors, meta)?;
    Ok(MergedSplit { split, path: path.to_path_buf(), episodes, rows: n })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_specs_parse_and_cover_the_range_once() {
        assert_eq!(Shard::parse("1/4"), Ok(Shard { index: 1, count: 4 }));
        for bad in ["3/2", "0/0", "2/2", "-1/2", "1", "a/b", "1/2/3", "", "0/1000001"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        for total in [0usize, 1, 7, 100, 1001] {
            for count in [1usize, 2, 3, 8, 13] {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.range(total);
                    assert_eq!(r.start, next);
                    next = r.end;
                }
                assert_eq!(next, total);
            }
        }
    }
}
