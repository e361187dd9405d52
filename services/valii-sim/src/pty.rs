//! Opening a pseudo-terminal for the simulator: the master side is the controller's end of the
//! line, the slave path is what the host opens (`pty <path>` on the first line of stdout).
//!
//! Not used in the tick: opening allocates (the path string).

use std::ffi::CStr;
use std::os::fd::{FromRawFd, OwnedFd};

/// An open pseudo-terminal pair, raw mode.
#[derive(Debug)]
pub struct Pty {
    pub master: OwnedFd,
    /// Kept open so the master never sees a hang-up while no host is attached.
    pub slave: OwnedFd,
    pub path: String,
}

/// Opens a pty in raw mode (8 bits, no echo, no line discipline processing).
pub fn open_pty() -> std::io::Result<Pty> {
    let mut master = 0;
    let mut slave = 0;
    let mut name = [0 as libc::c_char; 256];
    // SAFETY: a zeroed termios is a valid value to pass to cfmakeraw.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: t is valid.
    unsafe { libc::cfmakeraw(&mut t) };
    t.c_cflag |= libc::CREAD | libc::CLOCAL;
    // SAFETY: all pointers valid; name has room for any pty path.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            &t,
            std::ptr::null(),
        )
    };
    if rc != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: openpty returned two fresh descriptors we now own.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    // SAFETY: openpty wrote a NUL-terminated name.
    let path = unsafe { CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    use std::os::fd::AsRawFd;
    // SAFETY: valid descriptor.
    unsafe {
        let fl = libc::fcntl(master.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(master.as_raw_fd(), libc::F_SETFL, fl | libc::O_NONBLOCK);
    }
    Ok(Pty {
        master,
        slave,
        path,
    })
}
