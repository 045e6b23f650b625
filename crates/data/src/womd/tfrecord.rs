//! TFRecord framing: `u64 length`, `u32 masked CRC32C of the length`, the bytes, `u32
//! masked CRC32C of the bytes` (little-endian). Both checksums are verified.

use std::io::{self, Read, Write};

/// CRC32C (Castagnoli), table-driven.
fn crc32c(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, entry) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0x82F6_3B78 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *entry = c;
        }
        t
    });
    !data.iter().fold(!0u32, |c, &b| {
        table[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

/// TFRecord's checksum: CRC32C rotated and offset, so that CRCs of CRCs stay useful.
pub fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("record {record}: {source}")]
    Io { record: u64, source: io::Error },
    #[error("record {record}: truncated ({what})")]
    Truncated { record: u64, what: &'static str },
    #[error("record {record}: the length checksum does not match (corrupt or not a TFRecord file)")]
    LengthChecksum { record: u64 },
    #[error("record {record}: the data checksum does not match (corrupt record)")]
    DataChecksum { record: u64 },
    #[error("record {record}: length {length} is implausible (corrupt or not a TFRecord file)")]
    TooLong { record: u64, length: u64 },
}

/// The longest record the reader takes (a WOMD scenario is a few MB).
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// Reads records one at a time, in constant memory.
pub struct RecordReader<R: Read> {
    input: R,
    next: u64,
    done: bool,
}

impl<R: Read> RecordReader<R> {
    pub fn new(input: R) -> Self {
        RecordReader {
            input,
            next: 0,
            done: false,
        }
    }

    /// Fills `buf` completely; `Ok(false)` at a clean end of input before any byte.
    fn fill(
        &mut self,
        buf: &mut [u8],
        record: u64,
        what: &'static str,
    ) -> Result<bool, RecordError> {
        let mut read = 0;
        while read < buf.len() {
            match self.input.read(&mut buf[read..]) {
                Ok(0) if read == 0 => return Ok(false),
                Ok(0) => return Err(RecordError::Truncated { record, what }),
                Ok(n) => read += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(source) => return Err(RecordError::Io { record, source }),
            }
        }
        Ok(true)
    }

    fn read_record(&mut self) -> Result<Option<Vec<u8>>, RecordError> {
        let record = self.next;
        let mut header = [0u8; 12];
        if !self.fill(&mut header, record, "length")? {
            return Ok(None);
        }
        let len_bytes: [u8; 8] = header[..8].try_into().unwrap();
        if u32::from_le_bytes(header[8..].try_into().unwrap()) != masked_crc(&len_bytes) {
            return Err(RecordError::LengthChecksum { record });
        }
        let length = u64::from_le_bytes(len_bytes);
        if length > MAX_RECORD_BYTES {
            return Err(RecordError::TooLong { record, length });
        }
        // Read what is there rather than allocate what the header claims: a damaged
        // file cannot make the reader reserve more memory than the file holds.
        let mut data = Vec::new();
        match (&mut self.input).take(length).read_to_end(&mut data) {
            Ok(n) if n as u64 == length => {}
            Ok(_) => {
                return Err(RecordError::Truncated {
                    record,
                    what: "data",
                });
            }
            Err(source) => return Err(RecordError::Io { record, source }),
        }
        let mut crc = [0u8; 4];
        if !self.fill(&mut crc, record, "data checksum")? {
            return Err(RecordError::Truncated {
                record,
                what: "data checksum",
            });
        }
        if u32::from_le_bytes(crc) != masked_crc(&data) {
            return Err(RecordError::DataChecksum { record });
        }
        self.next += 1;
        Ok(Some(data))
    }
}

impl<R: Read> Iterator for RecordReader<R> {
    type Item = Result<Vec<u8>, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.read_record().transpose();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

/// Appends one record.
pub fn write_record(out: &mut impl Write, data: &[u8]) -> io::Result<()> {
    let len = (data.len() as u64).to_le_bytes();
    out.write_all(&len)?;
    out.write_all(&masked_crc(&len).to_le_bytes())?;
    out.write_all(data)?;
    out.write_all(&masked_crc(data).to_le_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claimed_length_beyond_the_data_is_truncation_not_an_allocation() {
        // A header that claims 200 MiB (with a valid length checksum), then nothing.
        let length = (200u64 << 20).to_le_bytes();
        let mut file = length.to_vec();
        file.extend_from_slice(&masked_crc(&length).to_le_bytes());
        let got = RecordReader::new(file.as_slice()).next().unwrap();
        assert!(matches!(got, Err(RecordError::Truncated { what: "data", .. })), "{got:?}");
        // Beyond the limit: refused from the header alone.
        let length = (MAX_RECORD_BYTES + 1).to_le_bytes();
        let mut file = length.to_vec();
        file.extend_from_slice(&masked_crc(&length).to_le_bytes());
        assert!(matches!(RecordReader::new(file.as_slice()).next(), Some(Err(RecordError::TooLong { .. }))));
    }

    #[test]
    fn crc32c_check_value() {
        // The standard CRC32C check value.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn round_trip_and_damage() {
        let mut file = Vec::new();
        for r in [b"first".as_slice(), b"", b"third record"] {
            write_record(&mut file, r).unwrap();
        }
        let back: Vec<Vec<u8>> = RecordReader::new(file.as_slice())
            .map(Result::unwrap)
            .collect();
        assert_eq!(back, [b"first".to_vec(), vec![], b"third record".to_vec()]);

        let mut flipped = file.clone();
        flipped[13] ^= 1; // a data byte of record 0
        assert!(matches!(
            RecordReader::new(flipped.as_slice()).next(),
            Some(Err(RecordError::DataChecksum { record: 0 }))
        ));
        let mut bad_len = file.clone();
        bad_len[0] ^= 4;
        assert!(matches!(
            RecordReader::new(bad_len.as_slice()).next(),
            Some(Err(RecordError::LengthChecksum { record: 0 }))
        ));
        let cut = &file[..file.len() - 3];
        let results: Vec<_> = RecordReader::new(cut).collect();
        assert_eq!(results.len(), 3);
        assert!(matches!(
            results[2],
            Err(RecordError::Truncated { record: 2, .. })
        ));
    }
}
