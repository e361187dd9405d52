//! One system per service prefix: a run holds an exclusive `flock(2)` on a file of its prefix in
//! iceoryx2's folder ([`servo_messages::ipc::root_dir`], so systems in other iceoryx2 folders
//! do not meet) for as long as it runs, the file naming the holder: its pid, start time and out
//! dir. A second `servo demo`, `servo up` or `servo soak` on the prefix cannot take it and is
//! refused before it starts anything ([`InUse`], naming the running system). The kernel drops
//! the lock when its holder dies, so a file left by a crashed run never blocks the next one; a
//! run that ends removes its file.

use std::{
    fs::File,
    io::Write,
    os::{fd::AsRawFd, unix::fs::OpenOptionsExt},
    path::{Path, PathBuf},
    time::{Duration, Instant},
};

use anyhow::Context;

/// The running system that holds a prefix, as its lock file names it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Holder {
    pub pid: Option<u32>,
    /// When it started (RFC 3339, UTC).
    pub started: String,
    /// Its run's folder.
    pub out: String,
}

impl Holder {
    fn text(&self) -> String {
        format!(
            "pid {}\nstarted {}\nout {}\n",
            self.pid.unwrap_or(0),
            self.started,
            self.out
        )
    }

    fn parse(text: &str) -> Option<Self> {
        let mut h = Holder::default();
        for line in text.lines() {
            match line.split_once(' ') {
                Some(("pid", v)) => h.pid = v.trim().parse().ok(),
                Some(("started", v)) => h.started = v.to_string(),
                Some(("out", v)) => h.out = v.to_string(),
                _ => {}
            }
        }
        h.pid.map(|_| h)
    }
}

/// A prefix is held by a running system.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InUse {
    pub prefix: String,
    pub lock: PathBuf,
    /// `None` when its file could not be read (being written, or unreadable).
    pub holder: Option<Holder>,
}

impl std::fmt::Display for InUse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "service prefix {:?} is in use by a running system: ",
            self.prefix
        )?;
        match &self.holder {
            Some(h) => write!(
                f,
                "pid {}, started {}, out dir {}",
                h.pid.unwrap_or(0),
                h.started,
                h.out
            )?,
            None => write!(f, "its holder is not named")?,
        }
        write!(
            f,
            " (lock {}). One system per prefix: stop it first (`servo stop` with its \
             configuration) or give this one another system.service_prefix",
            self.lock.display()
        )
    }
}

impl std::error::Error for InUse {}

/// The held lock of a prefix; dropping it (at the run's end) lets the next system take it.
#[derive(Debug)]
pub struct PrefixLock {
    /// Open for as long as the lock is held: the lock is this open file's.
    _file: File,
    path: PathBuf,
}

impl PrefixLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for PrefixLock {
    fn drop(&mut self) {
        // Removed while still held; a taker that opened it meanwhile sees it gone and retries
        // on a new file ([`take_in`]). The kernel unlocks as the file closes.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Takes the lock of `prefix` for a run writing into `out`; [`InUse`] (inside the error) when a
/// running system holds it.
pub fn take(prefix: &str, out: &Path) -> anyhow::Result<PrefixLock> {
    take_in(&servo_messages::ipc::root_dir()?, prefix, out)
}

/// The lock file of `prefix` (there while a system runs on it).
pub fn path_of(prefix: &str) -> anyhow::Result<PathBuf> {
    Ok(file_of(&servo_messages::ipc::root_dir()?, prefix))
}

/// The lock file of `prefix` in `dir`: the prefix's bytes other than letters, digits, `-`, `_`
/// and `.` as `%XX`, so that every prefix has a file of its own.
fn file_of(dir: &Path, prefix: &str) -> PathBuf {
    let mut name = String::from("servo-prefix-");
    for b in prefix.bytes() {
        if b.is_ascii_alphanumeric() || b"-_.".contains(&b) {
            name.push(b as char);
        } else {
            name.push_str(&format!("%{b:02X}"));
        }
    }
    name.push_str(".lock");
    dir.join(name)
}

fn take_in(dir: &Path, prefix: &str, out: &Path) -> anyhow::Result<PrefixLock> {
    use std::os::unix::fs::DirBuilderExt;
    // The mode iceoryx2 gives its own folder, when this run is the first to make it.
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o750)
        .create(dir)
        .with_context(|| format!("creating {}", dir.display()))?;
    let path = file_of(dir, prefix);
    let mut file = loop {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .with_context(|| format!("opening the prefix lock {}", path.display()))?;
        // SAFETY: flock(2) on a descriptor this function owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                return Err(InUse {
                    prefix: prefix.to_string(),
                    holder: read_holder(&path),
                    lock: path,
                }
                .into());
            }
            return Err(e).with_context(|| format!("locking {}", path.display()));
        }
        // Locked, but the file may be one its last holder removed after this opened it.
        use std::os::unix::fs::MetadataExt;
        let same = match (file.metadata(), std::fs::metadata(&path)) {
            (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
            _ => false,
        };
        if same {
            break file;
        }
    };
    let holder = Holder {
        pid: Some(std::process::id()),
        started: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        out: out.display().to_string(),
    };
    file.set_len(0)
        .and_then(|()| file.write_all(holder.text().as_bytes()))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(PrefixLock { _file: file, path })
}

/// The holder a lock file names; waits a little for a holder that has just taken it.
fn read_holder(path: &Path) -> Option<Holder> {
    let until = Instant::now() + Duration::from_millis(500);
    loop {
        let h = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| Holder::parse(&t));
        if h.is_some() || Instant::now() >= until {
            return h;
        }
        std::thread::park_timeout(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_run_on_a_prefix_is_refused_naming_the_first() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("iceoryx2");
        let first = take_in(&root, "cell/a", Path::new("/tmp/run-a")).unwrap();
        let e = take_in(&root, "cell/a", Path::new("/tmp/run-b")).unwrap_err();
        let in_use = e.downcast_ref::<InUse>().expect("InUse");
        let h = in_use.holder.as_ref().expect("a named holder");
        assert_eq!(h.pid, Some(std::process::id()));
        assert_eq!(h.out, "/tmp/run-a");
        let text = e.to_string();
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        assert!(text.contains("out dir /tmp/run-a"), "{text}");
        assert!(text.contains("started 20"), "{text}");
        // Another prefix is another system.
        let other = take_in(&root, "cell_a", Path::new("/tmp/run-c")).unwrap();
        assert_ne!(other.path(), first.path());
        // Released and removed at the run's end: the next run takes it.
        let path = first.path().to_path_buf();
        drop(first);
        assert!(!path.exists());
        let next = take_in(&root, "cell/a", Path::new("/tmp/run-b")).unwrap();
        let text = std::fs::read_to_string(next.path()).unwrap();
        assert!(text.contains("out /tmp/run-b"), "{text}");
    }

    #[test]
    fn a_file_left_by_a_dead_holder_does_not_block() {
        let dir = tempfile::tempdir().unwrap();
        let path = file_of(dir.path(), "servo");
        std::fs::write(&path, "pid 999999\nstarted then\nout /gone\n").unwrap();
        let lock = take_in(dir.path(), "servo", Path::new("/tmp/now")).unwrap();
        let text = std::fs::read_to_string(lock.path()).unwrap();
        assert!(
            text.contains("out /tmp/now") && !text.contains("/gone"),
            "{text}"
        );
    }
}
