//! MCAP files with compressed chunks (zstd, rosbag2's default through libmcap, or lz4),
//! rewritten with the same chunks uncompressed, so that the mcap crate's readers (built
//! without their C compression libraries) read them. The decoders are pure Rust
//! (`ruzstd`, `lz4_flex`).
//!
//! Records are copied as they are up to the data section's end; each compressed chunk
//! becomes an uncompressed one with the same records (so its CRC of the uncompressed
//! records still holds). The summary section is left out (its offsets would point into
//! the old file) and the footer says there is none; the readers here read linearly.

use std::io::Read;

use anyhow::{bail, Result};

const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0F;
/// A chunk larger than this uncompressed is refused (a damaged size, or a bomb).
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Little-endian fields of one record's body, each read naming what it is.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
    at: usize,
}

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|e| *e <= self.body.len());
        let Some(end) = end else {
            bail!(
                "the chunk at byte {} ends inside its {what} ({n} bytes at {} of {})",
                self.at,
                self.pos,
                self.body.len()
            );
        };
        let bytes = &self.body[self.pos..end];
        self.pos = end;
        Ok(bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes(b.try_into().unwrap_or([0; 4])))
    }
}

/// `bytes` with every compressed chunk uncompressed; the same bytes where none is.
pub fn uncompressed(bytes: Vec<u8>) -> Result<Vec<u8>> {
    let mut out: Option<Vec<u8>> = None;
    let mut pos = mcap::MAGIC.len();
    while let Some(header) = bytes.get(pos..pos + 9) {
        let op = header[0];
        let len = u64::from_le_bytes(header[1..9].try_into().unwrap_or([0; 8]));
        let start = pos + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .filter(|e| *e <= bytes.len());
        // A record cut short: what comes before is kept for the reader to read on to it.
        let Some(end) = end else { break };
        let record = &bytes[pos..end];
        match op {
            OP_CHUNK => match rewrite_chunk(&bytes[start..end], pos)? {
                Some(chunk) => out
                    .get_or_insert_with(|| bytes[..pos].to_vec())
                    .extend_from_slice(&chunk),
                None => {
                    if let Some(o) = out.as_mut() {
                        o.extend_from_slice(record);
                    }
                }
            },
            OP_DATA_END => {
                if let Some(mut o) = out {
                    o.extend_from_slice(record);
                    o.push(OP_FOOTER);
                    o.extend_from_slice(&20u64.to_le_bytes());
                    o.extend_from_slice(&[0; 20]);
                    o.extend_from_slice(mcap::MAGIC);
                    return Ok(o);
                }
                return Ok(bytes);
            }
            _ => {
                if let Some(o) = out.as_mut() {
                    o.extend_from_slice(record);
                }
            }
        }
        pos = end;
    }
    Ok(out.unwrap_or(bytes))
}

/// The chunk record (opcode and length included) with its records uncompressed, or None
/// where they are not compressed. `at`: the record's place in the file, for errors.
fn rewrite_chunk(body: &[u8], at: usize) -> Result<Option<Vec<u8>>> {
    let mut f = Fields { body, pos: 0, at };
    let times = f.take(16, "message times")?;
    let size = f.u64("uncompressed size")?;
    let crc = f.u32("uncompressed CRC")?;
    let name_len = f.u32("compression name")? as usize;
    let name = f.take(name_len, "compression name")?;
    let records_len = f.u64("records' length")?;
    let records = f.take(
        usize::try_from(records_len).unwrap_or(usize::MAX),
        "records",
    )?;
    if name.is_empty() {
        return Ok(None);
    }
    if size > MAX_CHUNK_BYTES {
        bail!("the chunk at byte {at} says it holds {size} bytes uncompressed; at most {MAX_CHUNK_BYTES} are read");
    }
    let mut plain = Vec::with_capacity(size as usize);
    let read = match name {
        b"zstd" => ruzstd::decoding::StreamingDecoder::new(records)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .and_then(|d| {
                d.take(size + 1)
                    .read_to_end(&mut plain)
                    .map_err(anyhow::Error::from)
            }),
        b"lz4" => lz4_flex::frame::FrameDecoder::new(records)
            .take(size + 1)
            .read_to_end(&mut plain)
            .map_err(anyhow::Error::from),
        other => bail!(
            "the chunk at byte {at} is compressed with {:?}; zstd and lz4 are read",
            String::from_utf8_lossy(other)
        ),
    };
    if let Err(e) = read {
        bail!(
            "the chunk at byte {at} ({}) does not decompress: {e}",
            String::from_utf8_lossy(name)
        );
    }
    if plain.len() as u64 != size {
        bail!(
            "the chunk at byte {at} ({}) decompresses to {} bytes, not the {size} it says",
            String::from_utf8_lossy(name),
            plain.len()
        );
    }
    let content = 16 + 8 + 4 + 4 + 8 + plain.len();
    let mut chunk = Vec::with_capacity(9 + content);
    chunk.push(OP_CHUNK);
    chunk.extend_from_slice(&(content as u64).to_le_bytes());
    chunk.extend_from_slice(times);
    chunk.extend_from_slice(&size.to_le_bytes());
    chunk.extend_from_slice(&crc.to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend_from_slice(&(plain.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&plain);
    Ok(Some(chunk))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file of one uncompressed chunk holding `records`, written by the mcap crate.
    fn plain_file() -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .create(&mut buf)
            .unwrap();
        let ch = w
            .add_channel(0, "/a", "cdr", &std::collections::BTreeMap::new())
            .unwrap();
        for i in 0..5u64 {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: i as u32,
                    log_time: i,
                    publish_time: i,
                },
                &[i as u8; 10],
            )
            .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        buf.into_inner()
    }

    #[test]
    fn a_file_without_compressed_chunks_is_left_as_it_is() {
        let file = plain_file();
        assert_eq!(uncompressed(file.clone()).unwrap(), file);
    }

    #[test]
    fn a_damaged_compressed_chunk_is_named_with_its_place() {
        // Mark the chunk as zstd without compressing it: it does not decompress.
        let mut file = plain_file();
        let at = (8..file.len())
            .find(|&i| file[i] == OP_CHUNK && file.get(i + 9 + 28..i + 9 + 32) == Some(&[0; 4]))
            .expect("the chunk");
        let mut changed = file[..at + 9 + 28].to_vec();
        changed.extend_from_slice(&4u32.to_le_bytes());
        changed.extend_from_slice(b"zstd");
        changed.extend_from_slice(&file[at + 9 + 32..]);
        let len = u64::from_le_bytes(file[at + 1..at + 9].try_into().unwrap()) + 4;
        changed[at + 1..at + 9].copy_from_slice(&len.to_le_bytes());
        file = changed;
        let err = uncompressed(file).unwrap_err().to_string();
        assert!(
            err.contains(&format!("chunk at byte {at} (zstd) does not decompress")),
            "{err}"
        );
    }
}
