//! The buffer's timestamp as the capture time the controller needs: the middle of the exposure,
//! on CLOCK_MONOTONIC. V4L2 stamps a buffer at the start of exposure (`TSTAMP_SRC_SOE`) or at
//! the end of the frame (`TSTAMP_SRC_EOF`, the default: the last line read out); the flags say
//! which, and on which clock. A timestamp on another clock than the monotonic one is refused:
//! the age of the pose could not be known. The driver's sequence numbers count the frames it
//! dropped.
//!
//! No allocation, no panic: arithmetic on the frame's numbers.

use crate::driver::CameraError;

/// `V4L2_BUF_FLAG_TIMESTAMP_MASK` and its values.
pub const TIMESTAMP_MASK: u32 = 0x0000_e000;
pub const TIMESTAMP_UNKNOWN: u32 = 0x0000_0000;
pub const TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
pub const TIMESTAMP_COPY: u32 = 0x0000_4000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_MASK` and its values.
pub const TSTAMP_SRC_MASK: u32 = 0x0007_0000;
pub const TSTAMP_SRC_EOF: u32 = 0x0000_0000;
pub const TSTAMP_SRC_SOE: u32 = 0x0001_0000;

/// Where the buffer's timestamp was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampSource {
    /// Start of exposure.
    StartOfExposure,
    /// End of frame: the last line read out.
    EndOfFrame,
}

/// Reads the flags: where the stamp was taken, or an error when it is not monotonic.
pub fn stamp_source(device: &str, flags: u32) -> Result<StampSource, CameraError> {
    if flags & TIMESTAMP_MASK != TIMESTAMP_MONOTONIC {
        return Err(CameraError::NotMonotonic {
            device: device.to_string(),
            flags,
        });
    }
    Ok(if flags & TSTAMP_SRC_MASK == TSTAMP_SRC_SOE {
        StampSource::StartOfExposure
    } else {
        StampSource::EndOfFrame
    })
}

/// The middle of the exposure for a buffer stamped at `stamp_ns` by `source`.
pub fn mid_exposure_ns(
    stamp_ns: u64,
    source: StampSource,
    exposure_ns: u64,
    readout_ns: u64,
) -> u64 {
    match source {
        StampSource::StartOfExposure => stamp_ns + exposure_ns / 2,
        StampSource::EndOfFrame => stamp_ns.saturating_sub(readout_ns + exposure_ns / 2),
    }
}

/// The frames of a stream: the drops the sequence shows, timestamps that went backwards.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCount {
    last_sequence: Option<u32>,
    last_stamp_ns: u64,
    pub frames: u64,
    /// Frames the driver counted and never handed over.
    pub dropped: u64,
    /// Frames whose timestamp was not after the previous one's (taken, counted).
    pub out_of_order: u64,
}

impl FrameCount {
    /// Takes in a frame; returns how many were dropped right before it.
    pub fn frame(&mut self, sequence: u32, stamp_ns: u64) -> u64 {
        self.frames += 1;
        let gap = match self.last_sequence {
            Some(last) => {
                let step = sequence.wrapping_sub(last);
                // A step back (a driver that restarted its count) is no drop.
                if step == 0 || step > u32::MAX / 2 {
                    0
                } else {
                    u64::from(step - 1)
                }
            }
            None => 0,
        };
        self.dropped += gap;
        if self.last_sequence.is_some() && stamp_ns <= self.last_stamp_ns {
            self.out_of_order += 1;
        }
        self.last_sequence = Some(sequence);
        self.last_stamp_ns = stamp_ns;
        gap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stamp_is_moved_to_the_middle_of_the_exposure() {
        let (exp, readout) = (2_000_000, 5_000_000);
        let soe = stamp_source("cam", TIMESTAMP_MONOTONIC | TSTAMP_SRC_SOE).unwrap();
        assert_eq!(soe, StampSource::StartOfExposure);
        assert_eq!(mid_exposure_ns(100_000_000, soe, exp, readout), 101_000_000);
        let eof = stamp_source("cam", TIMESTAMP_MONOTONIC).unwrap();
        assert_eq!(eof, StampSource::EndOfFrame);
        assert_eq!(mid_exposure_ns(100_000_000, eof, exp, readout), 94_000_000);
    }

    #[test]
    fn a_clock_other_than_the_monotonic_one_is_refused() {
        for flags in [
            TIMESTAMP_UNKNOWN,
            TIMESTAMP_COPY,
            TIMESTAMP_COPY | TSTAMP_SRC_SOE,
        ] {
            let e = stamp_source("/dev/video3", flags).unwrap_err();
            assert!(e.to_string().contains("/dev/video3"), "{e}");
            assert!(e.to_string().contains("not on the monotonic clock"), "{e}");
        }
    }

    #[test]
    fn gaps_in_the_sequence_are_dropped_frames() {
        let mut c = FrameCount::default();
        assert_eq!(c.frame(10, 1), 0);
        assert_eq!(c.frame(11, 2), 0);
        assert_eq!(c.frame(14, 3), 2);
        // Wrapping at 2^32.
        let mut w = FrameCount::default();
        w.frame(u32::MAX - 1, 1);
        assert_eq!(w.frame(1, 2), 2);
        // A restarted count is not a drop; a timestamp that did not advance is counted.
        assert_eq!(c.frame(0, 3), 0);
        assert_eq!((c.frames, c.dropped, c.out_of_order), (4, 2, 1));
    }
}
