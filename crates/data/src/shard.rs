//! Binary scenario shards: many scenarios in one file, each a zstd frame of postcard.
//!
//! Layout (all integers little-endian):
//!
//! ```text
//! magic            8 bytes  "PNSHARD\0"
//! container        u32      SHARD_VERSION
//! scenario format  u32      prospect_core::scenario::FORMAT_VERSION (reads from
//!                           OLDEST_FORMAT_VERSION on: a version-1 record decodes as
//!                           `scenario::version1` and is upgraded)
//! count            u64      number of records
//! count × record:  u32 byte length, then a zstd frame (with content checksum) whose
//!                  content is one `Scenario` in postcard encoding
//! ```
//!
//! postcard stores floats as their raw IEEE bits, so a shard holds exactly the values
//! the JSON held. Records are independent frames: a shard streams one scenario at a
//! time ([`ShardReader`]) or decodes in parallel when loaded whole ([`read_shard`]).
//! Every scenario is validated on write and on read.

use prospect_core::scenario::{FORMAT_VERSION, OLDEST_FORMAT_VERSION, Scenario, ScenarioError, version1};
use rayon::prelude::*;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

pub const SHARD_MAGIC: &[u8; 8] = b"PNSHARD\0";
pub const SHARD_VERSION: u32 = 1;
pub const SHARD_EXTENSION: &str = "shard";
const ZSTD_LEVEL: i32 = 9;
const HEADER_LEN: usize = 24;

#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a scenario shard (bad magic bytes)")]
    BadMagic { path: PathBuf },
    #[error(
        "{path}: shard container version {found} is not supported (this build reads {supported})"
    )]
    UnsupportedContainer {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error(
        "{path}: scenario format version {found} is not supported (this build reads versions 1 to {supported})"
    )]
    UnsupportedFormat {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{path}: truncated at record {record} of {count}")]
    Truncated {
        path: PathBuf,
        record: u64,
        count: u64,
    },
    #[error("{path}: {extra} bytes after the last of {count} records")]
    TrailingBytes {
        path: PathBuf,
        count: u64,
        extra: usize,
    },
    #[error("{path}: record {record} is corrupt: {message}")]
    Corrupt {
        path: PathBuf,
        record: u64,
        message: String,
    },
    #[error("{path}: record {record} (scenario {scenario_id}): {source}")]
    Invalid {
        path: PathBuf,
        record: u64,
        scenario_id: String,
        source: ScenarioError,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> ShardError + '_ {
    move |source| ShardError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Encodes one scenario as a shard record body (compressed).
fn encode_record(scenario: &Scenario) -> Vec<u8> {
    let raw = postcard::to_stdvec(scenario).expect("a scenario always serialises");
    let mut encoder = zstd::Encoder::new(Vec::with_capacity(raw.len() / 3), ZSTD_LEVEL)
        .expect("zstd level is valid");
    encoder.include_checksum(true).expect("checksum flag");
    encoder.write_all(&raw).expect("writing to memory");
    encoder.finish().expect("finishing in memory")
}

/// The largest decompressed record a shard may hold (a scenario is ~30 kB).
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

fn decode_record(path: &Path, format: u32, record: u64, body: &[u8]) -> Result<Scenario, ShardError> {
    let corrupt = |message: String| ShardError::Corrupt {
        path: path.to_path_buf(),
        record,
        message,
    };
    // Bounded: a damaged or hostile record cannot decompress into unbounded memory.
    let mut raw = Vec::new();
    let mut decoder = zstd::stream::read::Decoder::new(body).map_err(|e| corrupt(format!("decompression failed: {e}")))?;
    (&mut decoder)
        .take(MAX_RECORD_BYTES + 1)
        .read_to_end(&mut raw)
        .map_err(|e| corrupt(format!("decompression failed: {e}")))?;
    if raw.len() as u64 > MAX_RECORD_BYTES {
        return Err(corrupt(format!("a record decompresses to more than {MAX_RECORD_BYTES} bytes")));
    }
    let decoding = |e: postcard::Error| corrupt(format!("decoding failed: {e}"));
    let mut scenario: Scenario = if format == 1 {
        postcard::from_bytes::<version1::Scenario>(&raw).map_err(decoding)?.into()
    } else {
        postcard::from_bytes(&raw).map_err(decoding)?
    };
    let invalid = |scenario: &Scenario, source| ShardError::Invalid {
        path: path.to_path_buf(),
        record,
        scenario_id: scenario.scenario_id.clone(),
        source,
    };
    scenario.upgrade().map_err(|e| invalid(&scenario, e))?;
    scenario.validate().map_err(|e| invalid(&scenario, e))?;
    Ok(scenario)
}

fn header(count: u64) -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[..8].copy_from_slice(SHARD_MAGIC);
    h[8..12].copy_from_slice(&SHARD_VERSION.to_le_bytes());
    h[12..16].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    h[16..24].copy_from_slice(&count.to_le_bytes());
    h
}

/// The record count and the scenario format version of a shard's header.
fn parse_header(path: &Path, h: &[u8]) -> Result<(u64, u32), ShardError> {
    if h.len() < HEADER_LEN || &h[..8] != SHARD_MAGIC {
        return Err(ShardError::BadMagic {
            path: path.to_path_buf(),
        });
    }
    let word = |i: usize| u32::from_le_bytes(h[i..i + 4].try_into().unwrap());
    if word(8) != SHARD_VERSION {
        return Err(ShardError::UnsupportedContainer {
            path: path.to_path_buf(),
            found: word(8),
            supported: SHARD_VERSION,
        });
    }
    if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&word(12)) {
        return Err(ShardError::UnsupportedFormat {
            path: path.to_path_buf(),
            found: word(12),
            supported: FORMAT_VERSION,
        });
    }
    Ok((u64::from_le_bytes(h[16..24].try_into().unwrap()), word(12)))
}

/// Writes `scenarios` to a new shard at `path`; returns the file size in bytes.
/// Every scenario is validated first: an invalid one writes nothing.
pub fn write_shard(path: &Path, scenarios: &[Scenario]) -> Result<u64, ShardError> {
    for (record, s) in scenarios.iter().enumerate() {
        s.validate().map_err(|source| ShardError::Invalid {
            path: path.to_path_buf(),
            record: record as u64,
            scenario_id: s.scenario_id.clone(),
            source,
        })?;
    }
    let bodies: Vec<Vec<u8>> = scenarios.par_iter().map(encode_record).collect();
    let file = File::create(path).map_err(io_error(path))?;
    let mut out = BufWriter::new(file);
    out.write_all(&header(scenarios.len() as u64))
        .map_err(io_error(path))?;
    let mut size = HEADER_LEN as u64;
    for body in &bodies {
        let len = u32::try_from(body.len()).expect("a scenario compresses below 4 GiB");
        out.write_all(&len.to_le_bytes()).map_err(io_error(path))?;
        out.write_all(body).map_err(io_error(path))?;
        size += 4 + body.len() as u64;
    }
    out.flush().map_err(io_error(path))?;
    Ok(size)
}

/// Reads a whole shard, decoding records in parallel.
pub fn read_shard(path: &Path) -> Result<Vec<Scenario>, ShardError> {
    let bytes = std::fs::read(path).map_err(io_error(path))?;
    decode_shard(&bytes, path)
}

/// A whole shard's bytes decoded (`path` names it in errors).
pub fn decode_shard(bytes: &[u8], path: &Path) -> Result<Vec<Scenario>, ShardError> {
    let (count, format) = parse_header(path, bytes)?;
    let mut bodies = Vec::with_capacity(count.min(1 << 20) as usize);
    let mut at = HEADER_LEN;
    for record in 0..count {
        let truncated = || ShardError::Truncated {
            path: path.to_path_buf(),
            record,
            count,
        };
        let len_bytes = bytes.get(at..at + 4).ok_or_else(truncated)?;
        let len = u32::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
        let body = bytes.get(at + 4..at + 4 + len).ok_or_else(truncated)?;
        bodies.push(body);
        at += 4 + len;
    }
    if at != bytes.len() {
        return Err(ShardError::TrailingBytes {
            path: path.to_path_buf(),
            count,
            extra: bytes.len() - at,
        });
    }
    bodies
        .par_iter()
        .enumerate()
        .map(|(record, body)| decode_record(path, format, record as u64, body))
        .collect()
}

/// Streams a shard one scenario at a time, in constant memory.
pub struct ShardReader {
    path: PathBuf,
    input: BufReader<File>,
    format: u32,
    count: u64,
    next: u64,
}

impl ShardReader {
    pub fn open(path: &Path) -> Result<ShardReader, ShardError> {
        let mut input = BufReader::new(File::open(path).map_err(io_error(path))?);
        let mut h = [0u8; HEADER_LEN];
        input.read_exact(&mut h).map_err(|_| ShardError::BadMagic {
            path: path.to_path_buf(),
        })?;
        let (count, format) = parse_header(path, &h)?;
        Ok(ShardReader {
            path: path.to_path_buf(),
            input,
            format,
            count,
            next: 0,
        })
    }

    /// Number of scenarios the header announces.
    pub fn len(&self) -> u64 {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

impl Iterator for ShardReader {
    type Item = Result<Scenario, ShardError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.count {
            return None;
        }
        let record = self.next;
        self.next += 1;
        let truncated = || ShardError::Truncated {
            path: self.path.clone(),
            record,
            count: self.count,
        };
        let mut len = [0u8; 4];
        if self.input.read_exact(&mut len).is_err() {
            self.next = self.count;
            return Some(Err(truncated()));
        }
        // The length is not checksummed: read at most that much rather than allocating
        // it up front, so a damaged length cannot exhaust memory.
        let len = u64::from(u32::from_le_bytes(len));
        let mut body = Vec::new();
        if (&mut self.input).take(len).read_to_end(&mut body).is_err() || body.len() as u64 != len {
            self.next = self.count;
            return Some(Err(truncated()));
        }
        Some(decode_record(&self.path, self.format, record, &body))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

    fn scenes(n: u64) -> Vec<Scenario> {
        (0..n)
            .map(|s| junction_scenario(s, &SyntheticConfig::default()))
            .collect()
    }

    #[test]
    fn write_then_read_is_identical_both_ways() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.shard");
        let original = scenes(7);
        write_shard(&path, &original).unwrap();
        assert_eq!(read_shard(&path).unwrap(), original);
        let streamed: Vec<Scenario> = ShardReader::open(&path)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(streamed, original);
    }

    #[test]
    fn empty_shard_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.shard");
        write_shard(&path, &[]).unwrap();
        assert!(read_shard(&path).unwrap().is_empty());
        assert!(ShardReader::open(&path).unwrap().is_empty());
    }

    #[test]
    fn damage_is_reported_not_panicked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.shard");
        write_shard(&path, &scenes(3)).unwrap();
        let good = std::fs::read(&path).unwrap();

        let cut = dir.path().join("cut.shard");
        std::fs::write(&cut, &good[..good.len() - 10]).unwrap();
        assert!(matches!(
            read_shard(&cut),
            Err(ShardError::Truncated { record: 2, .. })
        ));
        let last = ShardReader::open(&cut).unwrap().last().unwrap();
        assert!(matches!(last, Err(ShardError::Truncated { record: 2, .. })));

        let mut flipped = good.clone();
        let mid = HEADER_LEN + 4 + 200;
        flipped[mid] ^= 0x55;
        let bad = dir.path().join("flipped.shard");
        std::fs::write(&bad, &flipped).unwrap();
        assert!(matches!(
            read_shard(&bad),
            Err(ShardError::Corrupt { record: 0, .. })
        ));

        let mut extra = good.clone();
        extra.extend_from_slice(b"junk");
        std::fs::write(&bad, &extra).unwrap();
        assert!(matches!(
            read_shard(&bad),
            Err(ShardError::TrailingBytes { extra: 4, .. })
        ));

        std::fs::write(&bad, b"{\"format_version\": 1}").unwrap();
        assert!(matches!(read_shard(&bad), Err(ShardError::BadMagic { .. })));

        let mut future = good.clone();
        future[8] = 99;
        std::fs::write(&bad, &future).unwrap();
        assert!(matches!(
            read_shard(&bad),
            Err(ShardError::UnsupportedContainer { found: 99, .. })
        ));
    }

    #[test]
    fn invalid_scenarios_are_not_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.shard");
        let mut s = scenes(2);
        s[1].tracks[0].x[5] = f64::NAN;
        let e = write_shard(&path, &s).unwrap_err();
        assert!(matches!(e, ShardError::Invalid { record: 1, .. }), "{e}");
        assert!(!path.exists());
    }
}
