//! TFRecord framing: per record a u64 little-endian length, the masked CRC32C of those 8
//! bytes, the data, and the masked CRC32C of the data (TensorFlow's `record_writer.cc`).

use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;

/// TensorFlow's CRC mask: rotate right by 15 bits and add a constant, so that a CRC of data
/// that itself holds CRCs stays well distributed.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends one framed record to `out`.
pub fn frame_record(out: &mut Vec<u8>, data: &[u8]) {
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
}

/// Writes a TFRecord file record by record to a temporary name, renamed on `finish`.
pub struct TfRecordWriter {
    file: std::io::BufWriter<std::fs::File>,
    tmp: std::path::PathBuf,
    path: std::path::PathBuf,
    scratch: Vec<u8>,
}

impl TfRecordWriter {
    pub fn create(path: &Path) -> Result<Self> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("records");
        let tmp = path.with_file_name(format!(".{name}.partial"));
        let file = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        Ok(Self { file: std::io::BufWriter::new(file), tmp, path: path.to_path_buf(), scratch: Vec::new() })
    }

    pub fn write(&mut self, data: &[u8]) -> Result<()> {
        self.scratch.clear();
        frame_record(&mut self.scratch, data);
        self.file.write_all(&self.scratch).with_context(|| format!("writing {}", self.tmp.display()))
    }

    pub fn finish(self) -> Result<()> {
        let file = self.file.into_inner().map_err(|e| e.into_error()).with_context(|| format!("writing {}", self.tmp.display()))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).with_context(|| format!("renaming {} to {}", self.tmp.display(), self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::bail;

    /// Every record of a TFRecord stream, checking both CRCs of each (the writer's tests read with it).
    fn parse_records(bytes: &[u8]) -> Result<Vec<Vec<u8>>> {
        let mut records = Vec::new();
        let mut at = 0usize;
        while at < bytes.len() {
            let i = records.len();
            if bytes.len() - at < 12 {
                bail!("record {i} at byte {at}: truncated header");
            }
            let len_bytes = &bytes[at..at + 8];
            let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes"));
            if crc != masked_crc32c(len_bytes) {
                bail!("record {i} at byte {at}: length CRC mismatch");
            }
            let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
            let body = at + 12;
            if len.checked_add(4).is_none_or(|n| n > bytes.len() - body) {
                bail!("record {i} at byte {at}: length {len} runs past the end of the file");
            }
            let data = &bytes[body..body + len];
            let crc = u32::from_le_bytes(bytes[body + len..body + len + 4].try_into().expect("4 bytes"));
            if crc != masked_crc32c(data) {
                bail!("record {i} at byte {at}: data CRC mismatch");
            }
            records.push(data.to_vec());
            at = body + len + 4;
        }
        Ok(records)
    }

    #[test]
    fn crc32c_and_mask_match_published_values() {
        // CRC-32C check value (RFC 3720 / iSCSI): "123456789" → 0xE3069283.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        // The mask by hand.
        let crc: u32 = 0xE306_9283;
        assert_eq!(masked_crc32c(b"123456789"), crc.rotate_right(15).wrapping_add(0xa282ead8));
        // An empty record as TensorFlow writes it: 8 zero bytes, then masked CRCs.
        let mut out = Vec::new();
        frame_record(&mut out, b"");
        assert_eq!(out.len(), 16);
        assert_eq!(&out[..8], &[0u8; 8]);
    }

    #[test]
    fn records_round_trip_and_corruption_is_found() {
        let mut bytes = Vec::new();
        frame_record(&mut bytes, b"first");
        frame_record(&mut bytes, &[7u8; 1000]);
        let r = parse_records(&bytes).unwrap();
        assert_eq!(r, vec![b"first".to_vec(), vec![7u8; 1000]]);
        let mut bad = bytes.clone();
        bad[14] ^= 1; // inside the first record's data
        assert!(parse_records(&bad).unwrap_err().to_string().contains("data CRC"));
        assert!(parse_records(&bytes[..bytes.len() - 2]).unwrap_err().to_string().contains("record 1"));
    }
}
