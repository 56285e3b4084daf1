//! Objectron's `geometry.pbdata`: a stream of records, each a 4-byte little-endian length
//! followed by one `ARFrame`. Reading keeps every record that is whole and decodes, and
//! reports the others by record index and byte offset.

use super::objectron::ArFrame;
use anyhow::{bail, Context, Result};
use prost::Message;
use std::path::Path;

/// The decoded stream: `frames[i]` is record `i` (`None` where it did not decode), plus
/// what was wrong with the file.
#[derive(Debug)]
pub struct PbdataStream {
    pub frames: Vec<Option<ArFrame>>,
    pub warnings: Vec<String>,
}

pub fn read_pbdata(path: &Path) -> Result<PbdataStream> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    parse_pbdata(&bytes).with_context(|| format!("reading {}", path.display()))
}

pub fn parse_pbdata(bytes: &[u8]) -> Result<PbdataStream> {
    if bytes.is_empty() {
        bail!("the file is empty: no ARFrame records");
    }
    let mut frames = Vec::new();
    let mut warnings = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let record = frames.len();
        let left = bytes.len() - at;
        if left < 4 {
            warnings.push(format!(
                "record {record} at byte {at}: only {left} bytes left, not enough for a 4-byte length; ignored (truncated file?)"
            ));
            break;
        }
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let body = at + 4;
        if len > bytes.len() - body {
            warnings.push(format!(
                "record {record} at byte {at}: its length prefix says {len} bytes but only {} remain; the record is dropped (truncated file?), {record} records kept",
                bytes.len() - body
            ));
            break;
        }
        match ArFrame::decode(&bytes[body..body + len]) {
            Ok(f) => frames.push(Some(f)),
            Err(e) => {
                warnings.push(format!("record {record} at byte {at}: not an ARFrame ({e}); skipped"));
                frames.push(None);
            }
        }
        at = body + len;
    }
    if frames.iter().all(Option::is_none) {
        bail!("no readable ARFrame record ({})", warnings.join("; "));
    }
    Ok(PbdataStream { frames, warnings })
}

/// Encodes frames as a `geometry.pbdata` stream (tests and tools that make sessions).
pub fn encode_pbdata(frames: &[ArFrame]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in frames {
        let body = f.encode_to_vec();
        out.extend_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&body);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::objectron::ArCamera;

    fn frame(t: f64) -> ArFrame {
        ArFrame { timestamp: Some(t), camera: Some(ArCamera { transform: vec![1.0; 16], ..Default::default() }), ..Default::default() }
    }

    #[test]
    fn round_trip_and_truncation() {
        let bytes = encode_pbdata(&[frame(0.0), frame(1.0), frame(2.0)]);
        let s = parse_pbdata(&bytes).unwrap();
        assert_eq!(s.frames.len(), 3);
        assert!(s.warnings.is_empty());
        assert_eq!(s.frames[2].as_ref().unwrap().timestamp, Some(2.0));

        // The last record cut short: the first two are kept, the warning names record 2.
        let s = parse_pbdata(&bytes[..bytes.len() - 3]).unwrap();
        assert_eq!(s.frames.len(), 2);
        assert!(s.warnings[0].contains("record 2"), "{:?}", s.warnings);

        // Two stray bytes after the last record.
        let mut tail = bytes.clone();
        tail.extend_from_slice(&[1, 2]);
        let s = parse_pbdata(&tail).unwrap();
        assert_eq!(s.frames.len(), 3);
        assert!(s.warnings[0].contains("record 3") && s.warnings[0].contains("4-byte"), "{:?}", s.warnings);
    }

    #[test]
    fn garbage_records_are_skipped_and_empty_files_refused() {
        let mut bytes = encode_pbdata(&[frame(0.0)]);
        // A record whose body is not a protobuf message (an invalid wire type).
        bytes.extend_from_slice(&3u32.to_le_bytes());
        bytes.extend_from_slice(&[0xff, 0xff, 0xff]);
        bytes.extend_from_slice(&encode_pbdata(&[frame(2.0)]));
        let s = parse_pbdata(&bytes).unwrap();
        assert_eq!(s.frames.len(), 3);
        assert!(s.frames[1].is_none());
        assert!(s.warnings[0].contains("record 1"), "{:?}", s.warnings);

        assert!(parse_pbdata(&[]).unwrap_err().to_string().contains("empty"));
        let huge = u32::MAX.to_le_bytes();
        let e = parse_pbdata(&huge).unwrap_err().to_string();
        assert!(e.contains("no readable") && e.contains("length prefix"), "{e}");
    }
}
