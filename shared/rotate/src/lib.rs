//! Size- and age-limited files for what a long run writes (`servo up` runs for days): control's
//! `telemetry.csv` and `.hlog` files, the processes' `.log` files, the supervisor's `audit.log`.
//!
//! A file grows to [`Policy::max_file_bytes`], then is renamed `<stem>.<n>.<ext>` (`n` counting
//! up from 00001, so names sort by age) and a new file starts under the first name. Of the
//! renamed files, at most [`Policy::keep_files`] are kept, none older than
//! [`Policy::max_age`]. Two ways in:
//!
//! - [`RotatingFile`], for a writer of records that starts each file with the same header (a
//!   CSV header, a histogram log's header): it rotates only between records, in
//!   [`RotatingFile::end_record`], so no record is split and every file reads on its own.
//! - [`copy_truncate`], for a file another process appends to through its own descriptor (a
//!   child's stderr, opened `O_APPEND`): copied to the next name, then truncated in place.
//!
//! The `file-rotate` crate rotates a `Write` by size and age, but cannot start each file with a
//! header, which the CSV and histogram-log readers need; hence this small crate.
//!
//! Not for the real-time thread: everything here allocates and does file I/O.

use std::{
    fs::File,
    io::{self, BufWriter, Write},
    path::{Path, PathBuf},
    time::{Duration, SystemTime},
};

/// How large a file grows, how many renamed files are kept and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Policy {
    /// A file past this size is rotated (at the next record boundary).
    pub max_file_bytes: u64,
    /// Renamed files kept, newest first; older ones are removed.
    pub keep_files: usize,
    /// Renamed files older than this (by modification time) are removed.
    pub max_age: Duration,
}

impl Policy {
    /// Never rotates, never removes.
    pub const UNLIMITED: Policy = Policy {
        max_file_bytes: u64::MAX,
        keep_files: usize::MAX,
        max_age: Duration::MAX,
    };
}

/// `dir/stem.ext` split into its parts (`ext` empty when there is none).
fn parts(path: &Path) -> (PathBuf, String, String) {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    (dir, stem, ext)
}

/// The name of the `n`th renamed file of `path`.
pub fn rotated_name(path: &Path, n: u32) -> PathBuf {
    let (dir, stem, ext) = parts(path);
    if ext.is_empty() {
        dir.join(format!("{stem}.{n:05}"))
    } else {
        dir.join(format!("{stem}.{n:05}.{ext}"))
    }
}

/// The renamed files of `path` with their numbers, oldest first.
pub fn rotated(path: &Path) -> io::Result<Vec<(u32, PathBuf)>> {
    let (dir, stem, ext) = parts(path);
    let mut found = Vec::new();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&stem).and_then(|r| r.strip_prefix('.')) else {
            continue;
        };
        let digits = if ext.is_empty() {
            Some(rest)
        } else {
            rest.strip_suffix(&ext).and_then(|r| r.strip_suffix('.'))
        };
        if let Some(n) = digits
            .filter(|d| d.len() == 5 && d.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|d| d.parse().ok())
        {
            found.push((n, entry.path()));
        }
    }
    found.sort();
    Ok(found)
}

/// Every file of `path`, oldest first: the renamed ones, then `path` itself if it exists.
pub fn segments(path: &Path) -> io::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = rotated(path)?.into_iter().map(|(_, p)| p).collect();
    if path.exists() {
        v.push(path.to_path_buf());
    }
    Ok(v)
}

/// Removes the renamed files of `path` beyond `policy` (too many, too old); returns them.
pub fn prune(path: &Path, policy: &Policy) -> io::Result<Vec<PathBuf>> {
    let files = rotated(path)?;
    let now = SystemTime::now();
    let excess = files.len().saturating_sub(policy.keep_files);
    let mut removed = Vec::new();
    for (i, (_, p)) in files.into_iter().enumerate() {
        let too_old = std::fs::metadata(&p)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|m| now.duration_since(m).ok())
            .is_some_and(|age| age > policy.max_age);
        if i < excess || too_old {
            match std::fs::remove_file(&p) {
                Ok(()) => removed.push(p),
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(e),
            }
        }
    }
    Ok(removed)
}

/// The number the next renamed file of `path` takes.
fn next_number(path: &Path) -> io::Result<u32> {
    Ok(rotated(path)?.last().map_or(1, |(n, _)| n + 1))
}

/// When `path` is past the policy's size: copies it to its next renamed file and truncates it
/// (for a file another process keeps appending to with `O_APPEND`, which then writes at the new
/// end), then prunes. A line being written at that moment may be split between the two files.
/// Returns whether it rotated.
pub fn copy_truncate(path: &Path, policy: &Policy) -> io::Result<bool> {
    let len = match std::fs::metadata(path) {
        Ok(m) => m.len(),
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(e),
    };
    if len <= policy.max_file_bytes {
        return Ok(false);
    }
    let to = rotated_name(path, next_number(path)?);
    std::fs::copy(path, &to)?;
    std::fs::OpenOptions::new()
        .write(true)
        .open(path)?
        .set_len(0)?;
    prune(path, policy)?;
    Ok(true)
}

/// A file of records that rotates between records, each file starting with `header`.
#[derive(Debug)]
pub struct RotatingFile {
    path: PathBuf,
    header: Vec<u8>,
    policy: Policy,
    file: BufWriter<File>,
    written: u64,
}

impl RotatingFile {
    /// Creates `path` (truncating it, and removing the renamed files an earlier run left, as
    /// the new run replaces that run's file) and writes `header`.
    pub fn create(path: &Path, header: Vec<u8>, policy: Policy) -> io::Result<Self> {
        for (_, old) in rotated(path)? {
            let _ = std::fs::remove_file(old);
        }
        let mut file = BufWriter::new(File::create(path)?);
        file.write_all(&header)?;
        Ok(Self {
            path: path.to_path_buf(),
            written: header.len() as u64,
            header,
            policy,
            file,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes in the current file, header included.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// A record ends here: rotates when the file is past its size.
    pub fn end_record(&mut self) -> io::Result<()> {
        if self.written <= self.policy.max_file_bytes {
            return Ok(());
        }
        self.file.flush()?;
        let to = rotated_name(&self.path, next_number(&self.path)?);
        std::fs::rename(&self.path, &to)?;
        self.file = BufWriter::new(File::create(&self.path)?);
        self.file.write_all(&self.header)?;
        self.written = self.header.len() as u64;
        prune(&self.path, &self.policy)?;
        Ok(())
    }
}

impl Write for RotatingFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(max: u64, keep: usize) -> Policy {
        Policy {
            max_file_bytes: max,
            keep_files: keep,
            max_age: Duration::from_secs(3600),
        }
    }

    #[test]
    fn records_stay_whole_and_every_file_has_the_header() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("telemetry.csv");
        let mut f = RotatingFile::create(&path, b"a,b\n".to_vec(), policy(20, 10)).unwrap();
        for i in 0..10 {
            writeln!(f, "{i},{}", i * 10).unwrap();
            f.end_record().unwrap();
        }
        f.flush().unwrap();
        let files = segments(&path).unwrap();
        assert!(files.len() >= 3, "{files:?}");
        assert_eq!(files.last().unwrap(), &path);
        let mut rows = Vec::new();
        for p in &files {
            let text = std::fs::read_to_string(p).unwrap();
            let mut lines = text.lines();
            assert_eq!(lines.next(), Some("a,b"), "{}", p.display());
            rows.extend(lines.map(str::to_string));
        }
        let want: Vec<String> = (0..10).map(|i| format!("{i},{}", i * 10)).collect();
        assert_eq!(rows, want, "every record once, in order, none split");
        assert_eq!(
            files[0].file_name().unwrap().to_str().unwrap(),
            "telemetry.00001.csv"
        );
    }

    #[test]
    fn only_the_newest_renamed_files_are_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("reply.hlog");
        let mut f = RotatingFile::create(&path, b"#h\n".to_vec(), policy(8, 2)).unwrap();
        for _ in 0..12 {
            f.write_all(b"0123456789\n").unwrap();
            f.end_record().unwrap();
        }
        let kept: Vec<u32> = rotated(&path).unwrap().iter().map(|(n, _)| *n).collect();
        assert_eq!(kept, [11, 12]);
    }

    #[test]
    fn a_new_run_removes_the_files_an_earlier_run_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("telemetry.csv");
        std::fs::write(rotated_name(&path, 3), "old").unwrap();
        std::fs::write(dir.path().join("telemetry.notanumber.csv"), "x").unwrap();
        let _f = RotatingFile::create(&path, Vec::new(), Policy::UNLIMITED).unwrap();
        assert!(rotated(&path).unwrap().is_empty());
        assert!(dir.path().join("telemetry.notanumber.csv").exists());
    }

    #[test]
    fn copy_truncate_keeps_what_was_written_and_old_files_age_out() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("vision.log");
        let mut appender = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap();
        appender.write_all(b"first line\n").unwrap();
        assert!(
            !copy_truncate(&path, &policy(100, 4)).unwrap(),
            "small: left alone"
        );
        assert!(copy_truncate(&path, &policy(5, 4)).unwrap());
        appender.write_all(b"second\n").unwrap();
        assert_eq!(
            std::fs::read_to_string(rotated_name(&path, 1)).unwrap(),
            "first line\n"
        );
        // O_APPEND: the writer goes on at the start of the truncated file, no hole.
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "second\n");
        // Everything renamed is older than a zero age limit.
        let removed = prune(
            &path,
            &Policy {
                max_age: Duration::ZERO,
                ..policy(5, 4)
            },
        )
        .unwrap();
        assert_eq!(removed, [rotated_name(&path, 1)]);
        assert!(path.exists(), "the current file is never pruned");
    }

    #[test]
    fn files_without_an_extension_rotate_too() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("audit");
        assert_eq!(rotated_name(&path, 7), dir.path().join("audit.00007"));
        std::fs::write(rotated_name(&path, 7), "").unwrap();
        assert_eq!(rotated(&path).unwrap().len(), 1);
    }
}
