//! Byte capture of the serial line, both ways, with CLOCK_MONOTONIC timestamps, in pcapng
//! (`servo link --dump FILE`). Wireshark opens it: one interface per direction (0: from the
//! controller, 1: to the controller), link type USER0 (147, "DLT_USER0"), timestamps in
//! nanoseconds since the machine booted (the monotonic clock, not the wall clock: Wireshark shows
//! them as dates in January 1970). Each packet is the bytes one read or one write moved, in
//! chunks of at most [`CHUNK`] bytes; DDCMP frames are not re-assembled.
//!
//! The driver records through a [`Tap`]: a wait-free ring (`rtrb`) the real-time side pushes to
//! (no allocation; a full ring drops the chunk and counts it); a [`CaptureWriter`] on another
//! thread drains it into the file. [`read`] reads a capture back, for [`crate::replay`].

use std::{io::Write, path::Path, time::Duration};

use pcap_file::{
    DataLink,
    pcapng::{
        Block, PcapNgReader, PcapNgWriter,
        blocks::{
            enhanced_packet::EnhancedPacketBlock,
            interface_description::{InterfaceDescriptionBlock, InterfaceDescriptionOption},
        },
    },
};

/// Largest chunk of bytes one ring slot holds.
pub const CHUNK: usize = 64;

/// Which way bytes went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Read from the line: the controller's bytes.
    FromController,
    /// Written to the line: the host's bytes.
    ToController,
}

impl Direction {
    fn interface(self) -> u32 {
        match self {
            Direction::FromController => 0,
            Direction::ToController => 1,
        }
    }
}

/// One chunk of bytes on the line.
#[derive(Debug, Clone, Copy)]
pub struct Chunk {
    /// CLOCK_MONOTONIC ns when the read returned or the write was made.
    pub t_ns: u64,
    pub dir: Direction,
    len: u8,
    bytes: [u8; CHUNK],
}

impl Chunk {
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }
}

/// The real-time side of a capture.
pub struct Tap {
    ring: rtrb::Producer<Chunk>,
    /// Chunks lost to a full ring.
    pub dropped: u64,
}

impl std::fmt::Debug for Tap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tap")
            .field("dropped", &self.dropped)
            .finish_non_exhaustive()
    }
}

impl Tap {
    /// Records `bytes` going `dir` at `t_ns`. Wait-free, no allocation.
    pub fn record(&mut self, t_ns: u64, dir: Direction, bytes: &[u8]) {
        for part in bytes.chunks(CHUNK) {
            let mut c = Chunk {
                t_ns,
                dir,
                len: part.len() as u8,
                bytes: [0; CHUNK],
            };
            c.bytes[..part.len()].copy_from_slice(part);
            if self.ring.push(c).is_err() {
                self.dropped += 1;
            }
        }
    }
}

/// A tap and the ring's reading end, `capacity` chunks deep.
pub fn tap(capacity: usize) -> (Tap, rtrb::Consumer<Chunk>) {
    let (ring, rx) = rtrb::RingBuffer::new(capacity);
    (Tap { ring, dropped: 0 }, rx)
}

/// Why a capture could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: block {block}: {message}")]
    Format {
        path: String,
        block: usize,
        message: String,
    },
}

/// Writes chunks into a pcapng file.
pub struct CaptureWriter<W: Write> {
    writer: PcapNgWriter<W>,
    path: String,
    /// Chunks written.
    pub chunks: u64,
}

impl<W: Write> std::fmt::Debug for CaptureWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CaptureWriter")
            .field("path", &self.path)
            .field("chunks", &self.chunks)
            .finish_non_exhaustive()
    }
}

fn interface(name: &'static str) -> InterfaceDescriptionBlock<'static> {
    InterfaceDescriptionBlock {
        linktype: DataLink::USER0,
        snaplen: CHUNK as u32,
        options: vec![
            InterfaceDescriptionOption::IfName(name.into()),
            // Nanosecond timestamps.
            InterfaceDescriptionOption::IfTsResol(9),
        ],
    }
}

impl<W: Write> CaptureWriter<W> {
    /// Starts a capture on `w` (named `path` in errors): the section header and the two
    /// interfaces.
    pub fn new(w: W, path: &str) -> Result<Self, CaptureError> {
        let err = |e: pcap_file::PcapError| CaptureError::File {
            path: path.to_string(),
            message: e.to_string(),
        };
        let mut writer = PcapNgWriter::new(w).map_err(err)?;
        for name in ["from controller", "to controller"] {
            writer.write_pcapng_block(interface(name)).map_err(err)?;
        }
        Ok(Self {
            writer,
            path: path.to_string(),
            chunks: 0,
        })
    }

    /// Writes one chunk.
    pub fn write(&mut self, c: &Chunk) -> Result<(), CaptureError> {
        let epb = EnhancedPacketBlock {
            interface_id: c.dir.interface(),
            timestamp: Duration::from_nanos(c.t_ns),
            original_len: c.len as u32,
            data: c.bytes().into(),
            options: vec![],
        };
        self.writer
            .write_pcapng_block(epb)
            .map_err(|e| CaptureError::File {
                path: self.path.clone(),
                message: e.to_string(),
            })?;
        self.chunks += 1;
        Ok(())
    }

    /// Writes everything waiting in `rx`.
    pub fn drain(&mut self, rx: &mut rtrb::Consumer<Chunk>) -> Result<usize, CaptureError> {
        let mut n = 0;
        while let Ok(c) = rx.pop() {
            self.write(&c)?;
            n += 1;
        }
        Ok(n)
    }

    /// The underlying writer (to flush it).
    pub fn get_mut(&mut self) -> &mut W {
        self.writer.get_mut()
    }
}

/// One packet of a capture read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Captured {
    pub t_ns: u64,
    pub dir: Direction,
    pub bytes: Vec<u8>,
}

/// Reads a capture written by [`CaptureWriter`]. A capture cut short (the process killed while
/// writing) ends at its last whole block.
pub fn read(path: &Path) -> Result<Vec<Captured>, CaptureError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| CaptureError::File {
        path: name.clone(),
        message: e.to_string(),
    })?;
    let mut reader = PcapNgReader::new(file).map_err(|e| CaptureError::Format {
        path: name.clone(),
        block: 0,
        message: format!("not a pcapng capture: {e}"),
    })?;
    let mut out = Vec::new();
    let mut block = 0;
    while let Some(b) = reader.next_block() {
        block += 1;
        let b = match b {
            Ok(b) => b,
            // A torn last block: what came before it stands.
            Err(pcap_file::PcapError::IncompleteBuffer) => break,
            Err(e) => {
                return Err(CaptureError::Format {
                    path: name,
                    block,
                    message: e.to_string(),
                });
            }
        };
        if let Block::EnhancedPacket(p) = b {
            let dir = match p.interface_id {
                0 => Direction::FromController,
                1 => Direction::ToController,
                other => {
                    return Err(CaptureError::Format {
                        path: name,
                        block,
                        message: format!("interface {other}: a capture of ours has 0 and 1"),
                    });
                }
            };
            out.push(Captured {
                t_ns: p.timestamp.as_nanos() as u64,
                dir,
                bytes: p.data.into_owned(),
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_go_through_the_ring_into_pcapng_and_back() {
        let (mut tap, mut rx) = tap(16);
        tap.record(1_000, Direction::ToController, &[0x05; 10]);
        tap.record(2_500, Direction::FromController, &[0x81; 100]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("line.pcapng");
        let file = std::fs::File::create(&path).unwrap();
        let mut w = CaptureWriter::new(file, "line.pcapng").unwrap();
        assert_eq!(w.drain(&mut rx).unwrap(), 3, "100 bytes are two chunks");
        w.get_mut().flush().unwrap();
        drop(w);
        let back = read(&path).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(
            back[0],
            Captured {
                t_ns: 1_000,
                dir: Direction::ToController,
                bytes: vec![0x05; 10]
            }
        );
        assert_eq!((back[1].t_ns, back[1].bytes.len()), (2_500, 64));
        assert_eq!(back[2].bytes.len(), 36);
        assert_eq!(back[2].dir, Direction::FromController);
    }

    #[test]
    fn a_full_ring_drops_and_counts() {
        let (mut tap, _rx) = tap(2);
        tap.record(1, Direction::ToController, &[0; 3 * CHUNK]);
        assert_eq!(tap.dropped, 1);
    }

    #[test]
    fn a_file_that_is_not_a_capture_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.pcapng");
        std::fs::write(&path, b"not a capture at all").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("x.pcapng"), "{e}");
    }
}
