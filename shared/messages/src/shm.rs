//! Where a pointer lives: the file behind the memory mapping that holds it, read from
//! `/proc/self/maps`. Used by tests and `servo status` to show that a frame is read in place from
//! the shared-memory segment the camera wrote, not from a copy. Reads a file: never call it from
//! the control loop.

/// The path of the file mapped at `ptr` in this process (`/dev/shm/iox2_...` for an iceoryx2
/// segment), or `None` when the address is anonymous memory or the maps cannot be read.
pub fn mapping_of<T>(ptr: *const T) -> Option<String> {
    let addr = ptr as usize;
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    maps.lines().find_map(|line| {
        let mut fields = line.split_whitespace();
        let range = fields.next()?;
        let (lo, hi) = range.split_once('-')?;
        let (lo, hi) = (
            usize::from_str_radix(lo, 16).ok()?,
            usize::from_str_radix(hi, 16).ok()?,
        );
        if addr < lo || addr >= hi {
            return None;
        }
        let path = fields.nth(4)?;
        Some(path.to_string())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn heap_memory_is_not_a_file_mapping() {
        let v = Box::new([0u8; 64]);
        assert!(mapping_of_is_not_shm(v.as_ptr()));
    }

    fn mapping_of_is_not_shm(p: *const u8) -> bool {
        super::mapping_of(p).is_none_or(|m| !m.starts_with("/dev/shm/"))
    }
}
