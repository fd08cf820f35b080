//! The outputs of a bake (SPEC 8): padding, the encoders (OpenEXR, 16-bit
//! PNG, JSON), and writing the files of one bake as one set, so that an
//! interrupted or failed run leaves the previous set as it was.

use std::io::Write;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::limits::NONE;
use crate::map::TexelMap;
use crate::quality::DisplacementImage;

mod encode;
mod exr_rle;
mod pad;
mod png16;

#[cfg(test)]
pub(crate) use encode::encode_png16_samples;
pub use encode::{
    encode_exr, encode_exr_u32, encode_exr_with, encode_png16, encode_png_rgb, png16_value,
    ExrCompression,
};
use encode::{encode_png16_rows, png16_row};

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so that `path` is either the old file or the whole new one.
///
/// # Errors
/// [`Error::Output`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let fail = |e: &dyn std::fmt::Display| Error::Output {
        path: path.into(),
        message: e.to_string(),
    };
    let tmp = temp_name(path);
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(&e));
    }
    Ok(())
}

/// The temporary name [`write_atomic`] uses beside `path`.
#[must_use]
pub fn temp_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Serializes `value` as pretty JSON.
///
/// # Errors
/// [`Error::Output`] naming `path` when it cannot be serialized.
pub fn json_bytes(path: &Path, value: &impl serde::Serialize) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(value).map_err(|e| Error::Output {
        path: path.into(),
        message: e.to_string(),
    })
}

/// The files of one run, written together: each to a temporary name
/// first, then every destination checked replaceable, then the old files
/// moved aside and the new ones renamed in; a failure at any step puts the
/// old set back and leaves no temporary file.
///
/// A set made [`OutputSet::in_folder`] starts each temporary file (written
/// by a thread of its own, its writeback begun) as the file is added, so
/// that the disk works while the program encodes the rest, and syncs them
/// all together before the renames; one made
/// [`OutputSet::new`] keeps its files in memory until
/// [`OutputSet::write`].
#[derive(Debug, Default)]
pub struct OutputSet {
    folder: Option<PathBuf>,
    files: Vec<(String, Body)>,
}

/// A file of an [`OutputSet`] before the set is written.
#[derive(Debug)]
enum Body {
    /// Held in memory.
    Bytes(Vec<u8>),
    /// Being written to its temporary name (the file, when written, to be
    /// synced with the others).
    Writing(std::thread::JoinHandle<std::io::Result<std::fs::File>>),
}

impl OutputSet {
    /// An empty set, held in memory until written.
    #[must_use]
    pub fn new() -> OutputSet {
        OutputSet::default()
    }

    /// An empty set for the folder `dir`, each file's temporary begun as
    /// it is added; write it into `dir`.
    #[must_use]
    pub fn in_folder(dir: &Path) -> OutputSet {
        OutputSet {
            folder: Some(dir.into()),
            files: Vec::new(),
        }
    }

    /// Adds a file, by its name in the output folder.
    pub fn add(&mut self, name: impl Into<String>, bytes: Vec<u8>) {
        let name = name.into();
        let body = match &self.folder {
            Some(dir) => {
                let tmp = temp_name(&dir.join(&name));
                Body::Writing(std::thread::spawn(move || write_unsynced(&tmp, &bytes)))
            }
            None => Body::Bytes(bytes),
        };
        self.files.push((name, body));
    }

    /// Adds a file whose encoder may fail, naming it in the error.
    ///
    /// # Errors
    /// [`Error::Output`] naming `dir/name` with the encoder's message.
    pub fn encode(
        &mut self,
        dir: &Path,
        name: &str,
        bytes: std::result::Result<Vec<u8>, String>,
    ) -> Result<()> {
        let bytes = bytes.map_err(|message| Error::Output {
            path: dir.join(name),
            message,
        })?;
        self.add(name, bytes);
        Ok(())
    }

    /// The names of the files, in the order added.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        self.files.iter().map(|(n, _)| n.clone()).collect()
    }

    /// Puts the files from the `start`-th on in the order of `names`
    /// (files added in parallel, in the order they were ready).
    fn order_from(&mut self, start: usize, names: &[&str]) {
        let rank = |n: &str| names.iter().position(|m| *m == n);
        self.files[start..].sort_by_key(|(n, _)| rank(n));
    }

    /// Writes every file into `dir` as one set.
    ///
    /// # Errors
    /// [`Error::Output`] naming the file at fault; the folder then holds
    /// what it held before.
    pub fn write(mut self, dir: &Path) -> Result<()> {
        debug_assert!(self.folder.as_deref().is_none_or(|f| f == dir));
        let dests: Vec<PathBuf> = self.files.iter().map(|(n, _)| dir.join(n)).collect();
        let temps: Vec<PathBuf> = dests.iter().map(|d| temp_name(d)).collect();
        let olds: Vec<PathBuf> = dests.iter().map(|d| backup_name(d)).collect();
        // In parallel: freeing a large file's blocks takes milliseconds.
        let clean = |paths: &[PathBuf]| {
            paths.par_iter().for_each(|p| {
                let _ = std::fs::remove_file(p);
            });
        };
        let fail = |path: &Path, e: &dyn std::fmt::Display| Error::Output {
            path: path.into(),
            message: e.to_string(),
        };
        // The temporary files are written in parallel, or waited for, then
        // synced together (one journal commit for all where the file
        // system batches them; the first file's sync no longer waits for
        // the last to be written); the first failure in the set's order
        // is the one reported.
        let written: Vec<std::io::Result<std::fs::File>> = std::mem::take(&mut self.files)
            .into_par_iter()
            .zip(&temps)
            .map(|((_, body), tmp)| match body {
                Body::Bytes(bytes) => write_unsynced(tmp, &bytes),
                Body::Writing(thread) => thread
                    .join()
                    .unwrap_or_else(|_| Err(std::io::Error::other("the writing thread failed"))),
            })
            .collect();
        let written: Vec<std::io::Result<()>> = std::thread::scope(|s| {
            let syncs: Vec<_> = written
                .into_iter()
                .map(|w| s.spawn(move || w?.sync_all()))
                .collect();
            syncs
                .into_iter()
                .map(|t| {
                    t.join()
                        .unwrap_or_else(|_| Err(std::io::Error::other("the syncing thread failed")))
                })
                .collect()
        });
        if let Some((k, Err(e))) = written.iter().enumerate().find(|(_, r)| r.is_err()) {
            clean(&temps);
            return Err(fail(&temps[k], e));
        }
        for d in &dests {
            if let Err(message) = replaceable(d) {
                clean(&temps);
                return Err(fail(d, &message));
            }
        }
        // Move the old files aside, then the new ones in; undo on failure.
        let mut moved: Vec<usize> = Vec::new();
        let mut placed: Vec<usize> = Vec::new();
        let mut result = Ok(());
        for (k, d) in dests.iter().enumerate() {
            if d.exists() {
                if let Err(e) = std::fs::rename(d, &olds[k]) {
                    result = Err(fail(d, &e));
                    break;
                }
                moved.push(k);
            }
        }
        if result.is_ok() {
            for (k, (tmp, d)) in temps.iter().zip(&dests).enumerate() {
                if let Err(e) = std::fs::rename(tmp, d) {
                    result = Err(fail(d, &e));
                    break;
                }
                placed.push(k);
            }
        }
        if result.is_err() {
            for &k in &placed {
                let _ = std::fs::remove_file(&dests[k]);
            }
            for &k in &moved {
                let _ = std::fs::rename(&olds[k], &dests[k]);
            }
        }
        clean(&temps);
        clean(&olds);
        result
    }
}

impl Drop for OutputSet {
    /// A set dropped unwritten (an error on the way) leaves no temporary
    /// file behind.
    fn drop(&mut self) {
        for (name, body) in self.files.drain(..) {
            if let (Body::Writing(thread), Some(dir)) = (body, &self.folder) {
                let _ = thread.join();
                let _ = std::fs::remove_file(temp_name(&dir.join(name)));
            }
        }
    }
}

/// Whether `path` can be replaced by a file: absent, or a file (not a
/// folder) in a folder that exists.
fn replaceable(path: &Path) -> std::result::Result<(), String> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            Err("a folder stands at this name; it cannot be replaced by a file".into())
        }
        Ok(_) | Err(_) => Ok(()),
    }
}

/// Writes `bytes` to a new file at `path` and asks the system to start
/// writing it to the disk (Linux), without waiting: the set syncs its
/// files together once all are written.
fn write_unsynced(path: &Path, bytes: &[u8]) -> std::io::Result<std::fs::File> {
    let mut f = std::fs::File::create(path)?;
    f.write_all(bytes)?;
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: `f` is an open file; SYNC_FILE_RANGE_WRITE only starts
        // the writeback of its pages (a failure leaves it to the sync).
        unsafe { libc::sync_file_range(f.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE) };
    }
    Ok(f)
}

/// Where [`OutputSet::write`] keeps an old file while it renames the new
/// set in.
fn backup_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.old", std::process::id()))
}

/// The outputs of one bake: the padded displacement image as EXR (with
/// `compression`) and PNG16 (of `[-D, D]`, `D = max_dist`), and with
/// `maps` the owner, winner and hit maps of the bake's map; encoded in
/// parallel with each other. The map is not needed for the displacement
/// alone, so that a caller may free its per-texel values first.
///
/// # Errors
/// [`Error::Output`] when an encoder fails.
pub fn bake_outputs(
    image: &DisplacementImage,
    max_dist: f64,
    maps: Option<&TexelMap>,
    compression: ExrCompression,
    dir: &Path,
    set: &mut OutputSet,
) -> Result<()> {
    let (w, h, padded) = (image.width, image.height, image.data.as_slice());
    type Encode<'a> = Box<dyn FnOnce() -> std::result::Result<Vec<u8>, String> + Send + 'a>;
    let mut jobs: Vec<(&str, Encode<'_>)> = vec![
        (
            "displacement.exr",
            Box::new(move || encode_exr_with(w, h, padded, compression)),
        ),
        (
            "displacement.png",
            Box::new(move || {
                // Each row's samples are made where the row is coded.
                let row = (w as usize).max(1);
                encode_png16_rows(w, h, |y, out| {
                    png16_row(&padded[y * row..(y + 1) * row], max_dist, out);
                })
            }),
        ),
    ];
    if let Some(map) = maps {
        jobs.push((
            "owner.exr",
            Box::new(move || encode_exr_u32(w, h, "owner", &map.owner)),
        ));
        jobs.push((
            "winner.exr",
            Box::new(move || encode_exr_u32(w, h, "winner", &map.winner)),
        ));
        jobs.push((
            "hit.png",
            Box::new(move || encode_png_rgb(w, h, &hit_picture(map))),
        ));
    }
    // Each file joins the set as soon as it is encoded (its writing may
    // begin while the others encode), then the set's order is the jobs'.
    let names: Vec<&str> = jobs.iter().map(|(name, _)| *name).collect();
    let start = set.files.len();
    let shared = std::sync::Mutex::new(&mut *set);
    let failures: Vec<Option<Error>> = jobs
        .into_par_iter()
        .map(|(name, job)| {
            let bytes = job();
            let mut set = shared
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            set.encode(dir, name, bytes).err()
        })
        .collect();
    set.order_from(start, &names);
    failures.into_iter().flatten().next().map_or(Ok(()), Err)
}

/// The hit map as RGB: black empty, grey a miss, white a hit.
fn hit_picture(map: &TexelMap) -> Vec<u8> {
    (0..map.owner.len())
        .flat_map(|t| {
            let v = if map.winner[t] != NONE {
                255
            } else if map.owner[t] != NONE {
                128
            } else {
                0
            };
            [v, v, v]
        })
        .collect()
}

/// The names in a folder, sorted (empty where it cannot be read).
#[must_use]
pub fn folder_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Creates an output folder if missing and checks that it can be written,
/// before any work is done rather than after it.
///
/// # Errors
/// [`Error::Output`] naming the folder.
pub fn prepare_folder(dir: &Path) -> Result<()> {
    if std::fs::metadata(dir).is_ok_and(|m| !m.is_dir()) {
        return Err(Error::Output {
            path: dir.into(),
            message: "it is a file, not a folder: the outputs need a folder of their own".into(),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::Output {
        path: dir.into(),
        message: e.to_string(),
    })?;
    let probe = temp_name(&dir.join("probe"));
    std::fs::write(&probe, b"").map_err(|e| Error::Output {
        path: dir.into(),
        message: format!("folder is not writable: {e}"),
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::pad::tests::scattered_map;
    use super::*;

    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dispbake-set-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn listing(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// A set that writes as files are added: the files land whole, in the
    /// jobs' order whatever order they were encoded in; one dropped
    /// unwritten, or whose writing fails, leaves no temporary behind.
    #[test]
    fn sets_written_as_files_are_added_leave_whole_files_or_nothing() {
        let dir = folder("streamed");
        let map = scattered_map(5, 70, 40);
        let image = map.padded_image(3);
        let mut set = OutputSet::in_folder(&dir);
        set.add("first.txt", b"first".to_vec());
        let (d, rle) = (map.max_dist, ExrCompression::Rle);
        bake_outputs(&image, d, Some(&map), rle, &dir, &mut set).unwrap();
        let want = [
            "first.txt",
            "displacement.exr",
            "displacement.png",
            "owner.exr",
            "winner.exr",
            "hit.png",
        ];
        assert_eq!(set.names(), want);
        set.write(&dir).unwrap();
        let mut sorted = want.map(String::from).to_vec();
        sorted.sort();
        assert_eq!(listing(&dir), sorted);
        assert_eq!(std::fs::read(dir.join("first.txt")).unwrap(), b"first");
        let exr = encode_exr_with(70, 40, &image.data, ExrCompression::Rle).unwrap();
        assert_eq!(std::fs::read(dir.join("displacement.exr")).unwrap(), exr);

        let mut set = OutputSet::in_folder(&dir);
        set.add("first.txt", b"second".to_vec());
        set.add("more.txt", b"more".to_vec());
        drop(set);
        assert_eq!(
            listing(&dir),
            sorted,
            "a dropped set leaves the folder as it was"
        );
        assert_eq!(std::fs::read(dir.join("first.txt")).unwrap(), b"first");

        let mut set = OutputSet::in_folder(&dir.join("missing"));
        set.add("first.txt", b"third".to_vec());
        let e = set.write(&dir.join("missing")).unwrap_err().to_string();
        assert!(e.contains("missing"), "{e}");
        assert_eq!(listing(&dir), sorted);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
