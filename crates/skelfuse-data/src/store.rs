//! The clip store: safetensors shard files, memory-mapped for reading and written one clip at a
//! time.
//!
//! A dataset's clips live in one or more shard files, each a plain safetensors file holding a
//! contiguous run of clips (tensor names `<clip index>/<view>` and `<clip index>/<view>/conf`,
//! the index counted over the whole dataset). Reading maps each shard and parses only its
//! header: opening costs the header, and a clip's bytes are read when the clip is asked for.
//! Writing appends each clip's tensors to a body file and, when the shard is full or the
//! dataset is finished, writes header + body under the shard's final name, so that memory
//! holds one clip at a time whatever the dataset's size.

use crate::error::{DataError, Result};
use crate::manifest::{check_clip_views, ClipData, ShardInfo, StoredEntry, ViewInfo, ViewKey, MANIFEST};
use memmap2::Mmap;
#[cfg(unix)]
use memmap2::UncheckedAdvice;
use safetensors::tensor::{Dtype, SafeTensors};
use skelfuse_core::Sequence;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Largest shard file the writer makes by default (a clip bigger than this gets a shard of its
/// own).
pub const DEFAULT_SHARD_BYTES: u64 = 2_000_000_000;

/// Byte ranges of one stored view inside its shard's map.
#[derive(Debug, Clone)]
struct ViewLoc {
    coords: (usize, usize),
    conf: (usize, usize),
}

/// A mapped shard and where each of its clips' views lies in it.
struct Shard {
    path: PathBuf,
    map: Mmap,
}

impl std::fmt::Debug for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shard").field("path", &self.path).field("bytes", &self.map.len()).finish()
    }
}

/// The clips of a dataset on disk, by memory map.
#[derive(Debug)]
pub struct MappedStore {
    shards: Vec<Shard>,
    /// Per clip: its shard and its views' byte ranges, in manifest view order.
    clips: Vec<(usize, Vec<(ViewKey, ViewLoc)>)>,
}

impl MappedStore {
    /// Maps the shards of a dataset directory and checks every header against the manifest's
    /// clips and views (names, dtypes, shapes, the file covered to its last byte), reading no
    /// clip data.
    /// `clips` are the entries the shards hold (clips, or recordings), in order.
    pub fn open<E: StoredEntry>(dir: &Path, shards: &[ShardInfo], clips: &[E], views: &BTreeMap<ViewKey, ViewInfo>) -> Result<Self> {
        let total: usize = shards.iter().map(|s| s.clips).sum();
        if total != clips.len() {
            return Err(DataError::Format { path: dir.join(MANIFEST), msg: format!("{} clips in the manifest, its shards hold {total}", clips.len()) });
        }
        let mut out = MappedStore { shards: Vec::with_capacity(shards.len()), clips: Vec::with_capacity(clips.len()) };
        let mut first = 0;
        for (k, info) in shards.iter().enumerate() {
            let path = dir.join(&info.file);
            let file = File::open(&path).map_err(|e| DataError::io(&path, e))?;
            // SAFETY: the map is read-only and the dataset's files are never written in place
            // (saving writes new files and renames); a file truncated under a running reader is
            // outside this contract, as with any mapped file.
            let map = unsafe { Mmap::map(&file) }.map_err(|e| DataError::io(&path, e))?;
            let bad = |msg: String| DataError::Format { path: path.clone(), msg };
            let (n, meta) = SafeTensors::read_metadata(&map).map_err(|e| bad(format!("not a valid safetensors file (truncated or damaged?): {e}")))?;
            let base = 8 + n;
            let expect = |name: &str, shape: &[usize], i: usize| -> Result<(usize, usize)> {
                let clip = &clips[i];
                let t = meta.info(name).ok_or_else(|| bad(format!("{} {i} ({}): tensor {name} missing", clip.entry_kind(), clip.entry_id())))?;
                if t.dtype != Dtype::F32 {
                    return Err(bad(format!("{} {i} ({}): tensor {name} is {:?}, expected F32", clip.entry_kind(), clip.entry_id(), t.dtype)));
                }
                if t.shape != shape {
                    return Err(bad(format!("{} {i} ({}): tensor {name} has shape {:?}, expected {shape:?}", clip.entry_kind(), clip.entry_id(), t.shape)));
                }
                Ok((base + t.data_offsets.0, base + t.data_offsets.1))
            };
            let mut stored = 0;
            for i in first..first + info.clips {
                let mut locs = Vec::with_capacity(views.len());
                for (key, view) in views {
                    let (t, j, d) = (clips[i].entry_frames(), view.layout.num_joints(), view.space.dims());
                    let coords = expect(&format!("{i}/{key}"), &[t, j, d], i)?;
                    let conf = expect(&format!("{i}/{key}/conf"), &[t, j], i)?;
                    locs.push((*key, ViewLoc { coords, conf }));
                    stored += 2;
                }
                out.clips.push((k, locs));
            }
            if meta.tensors().len() != stored {
                return Err(bad(format!("{} tensors, the manifest accounts for {stored} (clips {first}..{})", meta.tensors().len(), first + info.clips)));
            }
            out.shards.push(Shard { path, map });
            first += info.clips;
        }
        Ok(out)
    }

    /// Reads the views `wanted` of entry `i` (their values checked as [`Sequence::new`] checks them; an error names
    /// the shard file and the entry).
    pub fn read(&self, i: usize, info: &dyn StoredEntry, views: &BTreeMap<ViewKey, ViewInfo>, wanted: &dyn Fn(&ViewKey) -> bool) -> Result<ClipData> {
        self.read_frames(i, info, views, wanted, 0..info.entry_frames())
    }

    /// [`Self::read`] of the frames `frames` only (a window of a recording): only their bytes
    /// are read.
    pub fn read_frames(
        &self,
        i: usize,
        info: &dyn StoredEntry,
        views: &BTreeMap<ViewKey, ViewInfo>,
        wanted: &dyn Fn(&ViewKey) -> bool,
        frames: std::ops::Range<usize>,
    ) -> Result<ClipData> {
        let (k, locs) = &self.clips[i];
        let shard = &self.shards[*k];
        if frames.start >= frames.end || frames.end > info.entry_frames() {
            return Err(DataError::Format {
                path: shard.path.clone(),
                msg: format!("{} {i} ({}): frames {}..{} of {}", info.entry_kind(), info.entry_id(), frames.start, frames.end, info.entry_frames()),
            });
        }
        let n = frames.end - frames.start;
        let mut out = BTreeMap::new();
        let mut touched: Option<(usize, usize)> = None;
        // Only the views in `views` (a dataset being rewritten without some views has more in
        // its shards).
        for (key, loc, view) in locs.iter().filter(|(k, _)| wanted(k)).filter_map(|(k, l)| views.get(k).map(|v| (k, l, v))) {
            let (j, d) = (view.layout.num_joints(), view.space.dims());
            let c = (loc.coords.0 + 4 * frames.start * j * d, loc.coords.0 + 4 * frames.end * j * d);
            let f = (loc.conf.0 + 4 * frames.start * j, loc.conf.0 + 4 * frames.end * j);
            let coords = f32s(&shard.map[c.0..c.1]);
            let conf = f32s(&shard.map[f.0..f.1]);
            for (lo, hi) in [c, f] {
                touched = Some(touched.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
            }
            let seq = Sequence::new(view.layout, view.space, n, coords, conf).map_err(|e| DataError::Format {
                path: shard.path.clone(),
                msg: format!("{} {i} ({}): view {key}: {e}", info.entry_kind(), info.entry_id()),
            })?;
            out.insert(*key, seq);
        }
        // The clip's bytes are copied out: let its pages leave this process's resident set
        // (they stay in the page cache), so resident memory does not grow with the clips read.
        #[cfg(unix)]
        if let Some((lo, hi)) = touched {
            // SAFETY: the map is a read-only shared file mapping, for which MADV_DONTNEED only
            // drops page-table entries; a later read faults the same file bytes back in.
            let _ = unsafe { shard.map.unchecked_advise_range(UncheckedAdvice::DontNeed, lo, hi - lo) };
        }
        Ok(ClipData { views: out })
    }
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// A shard being written: its tensors' entries and the body file they are appended to.
struct OpenShard {
    body_path: PathBuf,
    body: BufWriter<File>,
    entries: Vec<(String, Vec<usize>, (usize, usize))>,
    bytes: usize,
    clips: usize,
}

/// Writes clips one at a time into shard files of at most `shard_bytes` each, under names no
/// earlier save used. Files it made are removed again if it is dropped unfinished, so a failed
/// write leaves the directory as it was.
pub struct ShardWriter {
    dir: PathBuf,
    stem: String,
    shard_bytes: u64,
    views: BTreeMap<ViewKey, ViewInfo>,
    done: Vec<ShardInfo>,
    open: Option<OpenShard>,
    clips: usize,
}

impl ShardWriter {
    /// A writer into `dir` (which must exist) for clips with exactly these views.
    pub fn new(dir: &Path, views: BTreeMap<ViewKey, ViewInfo>, shard_bytes: u64) -> Self {
        Self::named(dir, "clips", views, shard_bytes)
    }

    /// A writer whose files are named `KIND-<id>-<k>.safetensors` (`clips`, `recordings`).
    pub fn named(dir: &Path, kind: &'static str, views: BTreeMap<ViewKey, ViewInfo>, shard_bytes: u64) -> Self {
        let nonce = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        Self {
            dir: dir.to_path_buf(),
            stem: format!("{kind}-{:x}-{:x}", nonce, std::process::id()),
            shard_bytes: shard_bytes.max(1),
            views,
            done: Vec::new(),
            open: None,
            clips: 0,
        }
    }

    /// Clips written so far.
    pub fn len(&self) -> usize {
        self.clips
    }

    pub fn is_empty(&self) -> bool {
        self.clips == 0
    }

    fn shard_name(&self, k: usize) -> String {
        format!("{}-{k:05}.safetensors", self.stem)
    }

    /// Appends the next clip (index [`Self::len`]); its views must be the writer's views, with
    /// `info.frames` frames each.
    pub fn push(&mut self, info: &dyn StoredEntry, data: &ClipData) -> Result<()> {
        let i = self.clips;
        check_clip_views(info, data, &self.views).map_err(|msg| DataError::Format {
            path: PathBuf::from(format!("<{}>", info.entry_kind())),
            msg: format!("{} {i} ({}): {msg}", info.entry_kind(), info.entry_id()),
        })?;
        let size: usize = data.views.values().map(|seq| 4 * (seq.coords().len() + seq.conf().len())).sum();
        if let Some(open) = &self.open {
            if open.clips > 0 && (open.bytes + size) as u64 > self.shard_bytes {
                self.close_shard()?;
            }
        }
        if self.open.is_none() {
            let body_path = self.dir.join(format!("{}.body.tmp", self.shard_name(self.done.len())));
            let file = File::create(&body_path).map_err(|e| DataError::io(&body_path, e))?;
            self.open = Some(OpenShard { body_path, body: BufWriter::with_capacity(1 << 20, file), entries: Vec::new(), bytes: 0, clips: 0 });
        }
        let open = self.open.as_mut().expect("opened above");
        for (key, seq) in &data.views {
            for (name, shape, values) in [
                (format!("{i}/{key}"), vec![seq.frames(), seq.joints(), seq.dims()], seq.coords()),
                (format!("{i}/{key}/conf"), vec![seq.frames(), seq.joints()], seq.conf()),
            ] {
                let start = open.bytes;
                let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
                open.body.write_all(&bytes).map_err(|e| DataError::io(&open.body_path, e))?;
                open.bytes += bytes.len();
                open.entries.push((name, shape, (start, open.bytes)));
            }
        }
        open.clips += 1;
        self.clips += 1;
        Ok(())
    }

    /// Writes the open shard's header and body under its final name.
    fn close_shard(&mut self) -> Result<()> {
        let Some(open) = self.open.take() else { return Ok(()) };
        let OpenShard { body_path, body, entries, clips, .. } = open;
        let file = body.into_inner().map_err(|e| DataError::io(&body_path, e.into_error()))?;
        drop(file);
        let mut header = serde_json::Map::new();
        for (name, shape, (s, e)) in entries {
            header.insert(name, serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [s, e] }));
        }
        let mut header = serde_json::to_vec(&serde_json::Value::Object(header)).expect("header serializes");
        // safetensors pads the header with spaces so the data starts 8-byte aligned.
        while !header.len().is_multiple_of(8) {
            header.push(b' ');
        }
        let name = self.shard_name(self.done.len());
        let path = self.dir.join(&name);
        let tmp = self.dir.join(format!("{name}.tmp"));
        let write = || -> std::io::Result<()> {
            let mut out = BufWriter::with_capacity(1 << 20, File::create(&tmp)?);
            out.write_all(&(header.len() as u64).to_le_bytes())?;
            out.write_all(&header)?;
            std::io::copy(&mut File::open(&body_path)?, &mut out)?;
            out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            std::fs::rename(&tmp, &path)
        };
        let result = write().map_err(|e| DataError::io(&path, e));
        let _ = std::fs::remove_file(&body_path);
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result?;
        self.done.push(ShardInfo { file: name, clips });
        Ok(())
    }

    /// Closes the last shard and returns the shard list for the manifest. The caller writes
    /// the manifest; until it does, the files are new files nothing points to.
    pub fn finish(mut self) -> Result<Vec<ShardInfo>> {
        self.close_shard()?;
        // Taken, nothing is left for Drop to remove.
        Ok(std::mem::take(&mut self.done))
    }
}

impl Drop for ShardWriter {
    /// Removes what an unfinished writer made (after `finish` nothing is left to remove).
    fn drop(&mut self) {
        if let Some(open) = self.open.take() {
            drop(open.body);
            let _ = std::fs::remove_file(&open.body_path);
        }
        for s in &self.done {
            let _ = std::fs::remove_file(self.dir.join(&s.file));
        }
    }
}
