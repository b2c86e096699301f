//! The records a durian log is read from, parsed here rather than by the
//! mcap crate, so that no length in a damaged file is trusted before it is
//! checked against the bytes that hold it: every string, map and record
//! must fit in what encloses it, and a chunk is decompressed into a buffer
//! that grows with what the decompressor really produces, never beyond
//! what the chunk's header declares. (mcap 0.26 reserves a string's
//! declared u32 length before reading it, and a record's declared u64
//! length inside a chunk before decompressing it: a damaged log made it
//! ask for 4 GB, for 8e18 bytes, or overflow a capacity.)
//!
//! The mcap crate's sans-io reader still frames the file's own records
//! (with a record length limit of the file's size); only the records the
//! log reader uses are parsed: schema, channel, message, chunk, metadata.
//! The others (header, indexes, statistics, attachments) are skipped
//! unread.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::Read;

/// Opcodes of the records parsed here.
pub(super) mod op {
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const METADATA: u8 = 0x0C;
    pub const FOOTER: u8 = 0x02;
}

/// A record body being read front to back.
struct Body<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Body<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        let left = self.bytes.len() - self.at;
        match usize::try_from(n) {
            Ok(n) if n <= left => {
                let out = &self.bytes[self.at..self.at + n];
                self.at += n;
                Ok(out)
            }
            _ => Err(format!(
                "{what} of {n} bytes at byte {} of a {}-byte record body",
                self.at,
                self.bytes.len()
            )),
        }
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        Ok(u16::from_le_bytes(
            self.take(2, what)?.try_into().expect("2 bytes"),
        ))
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4 bytes"),
        ))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }

    /// A u32 length and that many bytes of UTF-8.
    fn str(&mut self, what: &str) -> Result<&'a str, String> {
        let len = self.u32(what)?;
        let bytes = self.take(len.into(), what)?;
        std::str::from_utf8(bytes).map_err(|e| format!("{what}: {e}"))
    }

    /// A map of strings: its u32 length in bytes, then key, value, ...
    fn string_map(&mut self, what: &str) -> Result<BTreeMap<String, String>, String> {
        let len = self.u32(what)?;
        let mut inner = Body::new(self.take(len.into(), what)?);
        let mut map = BTreeMap::new();
        while !inner.rest().is_empty() {
            let k = inner.str(what)?;
            let v = inner.str(what)?;
            if map.insert(k.to_owned(), v.to_owned()).is_some() {
                return Err(format!("{what}: key {k:?} twice"));
            }
        }
        Ok(map)
    }

    fn rest(&self) -> &'a [u8] {
        &self.bytes[self.at..]
    }
}

pub(super) struct Schema<'a> {
    pub id: u16,
    pub name: &'a str,
    pub encoding: &'a str,
}

pub(super) fn schema(body: &[u8]) -> Result<Schema<'_>, String> {
    let mut b = Body::new(body);
    Ok(Schema {
        id: b.u16("schema id")?,
        name: b.str("schema name")?,
        encoding: b.str("schema encoding")?,
    })
}

pub(super) struct Channel<'a> {
    pub id: u16,
    pub schema_id: u16,
    pub topic: &'a str,
    pub message_encoding: &'a str,
}

pub(super) fn channel(body: &[u8]) -> Result<Channel<'_>, String> {
    let mut b = Body::new(body);
    Ok(Channel {
        id: b.u16("channel id")?,
        schema_id: b.u16("channel schema id")?,
        topic: b.str("channel topic")?,
        message_encoding: b.str("channel message encoding")?,
    })
}

pub(super) struct MessageRecord<'a> {
    pub channel_id: u16,
    pub log_time: u64,
    pub data: &'a [u8],
}

pub(super) fn message(body: &[u8]) -> Result<MessageRecord<'_>, String> {
    let mut b = Body::new(body);
    let channel_id = b.u16("message channel id")?;
    let _sequence = b.u32("message sequence")?;
    let log_time = b.u64("message log time")?;
    let _publish_time = b.u64("message publish time")?;
    Ok(MessageRecord {
        channel_id,
        log_time,
        data: b.rest(),
    })
}

pub(super) struct Metadata {
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

pub(super) fn metadata(body: &[u8]) -> Result<Metadata, String> {
    let mut b = Body::new(body);
    Ok(Metadata {
        name: b.str("metadata name")?.to_owned(),
        metadata: b.string_map("metadata")?,
    })
}

pub(super) struct Chunk<'a> {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    pub records: &'a [u8],
}

pub(super) fn chunk(body: &[u8]) -> Result<Chunk<'_>, String> {
    let mut b = Body::new(body);
    let message_start_time = b.u64("chunk start time")?;
    let message_end_time = b.u64("chunk end time")?;
    let uncompressed_size = b.u64("chunk uncompressed size")?;
    let uncompressed_crc = b.u32("chunk CRC")?;
    let compression = b.str("chunk compression")?;
    let size = b.u64("chunk compressed size")?;
    let records = b.take(size, "chunk records")?;
    Ok(Chunk {
        message_start_time,
        message_end_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        records,
    })
}

/// The most a compressor can expand to per compressed byte: zstd's
/// densest block is a 128 KiB run from 4 bytes (lz4's densest is ~255),
/// so a declared size beyond this cannot be real.
const MAX_EXPANSION: u64 = 1 << 15;

/// A chunk's records, decompressed and checked against its CRC. The buffer
/// starts at a few times the compressed size (or the declared size, if
/// smaller) and grows only as output arrives.
pub(super) fn decompress<'a>(chunk: &Chunk<'a>) -> Result<Cow<'a, [u8]>, String> {
    let size = chunk.uncompressed_size;
    let compressed = chunk.records.len() as u64;
    let plausible = compressed.saturating_mul(MAX_EXPANSION).saturating_add(64);
    if size > plausible {
        return Err(format!(
            "the chunk declares {size} bytes uncompressed from {compressed} bytes"
        ));
    }
    let out: Cow<'a, [u8]> = match chunk.compression {
        "" => {
            if compressed != size {
                return Err(format!(
                    "an uncompressed chunk of {compressed} bytes declares {size}"
                ));
            }
            Cow::Borrowed(chunk.records)
        }
        // Decompressed in one call where the declared size is no more than
        // the stream would start with: a damaged size cannot make it
        // allocate more than the records can hold.
        "zstd" if size <= first_capacity(compressed) => {
            Cow::Owned(zstd_exactly(chunk.records, size)?)
        }
        "zstd" => {
            let decoder = zstd::stream::read::Decoder::with_buffer(chunk.records)
                .map_err(|e| format!("zstd: {e}"))?;
            Cow::Owned(read_bounded(decoder, size, compressed, "zstd")?)
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(chunk.records).map_err(|e| format!("lz4: {e}"))?;
            Cow::Owned(read_bounded(decoder, size, compressed, "lz4")?)
        }
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if chunk.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&out);
        if crc != chunk.uncompressed_crc {
            return Err(format!(
                "CRC {crc:#010x} of the records, the chunk says {:#010x}",
                chunk.uncompressed_crc
            ));
        }
    }
    Ok(out)
}

/// What a stream's buffer starts with for `compressed` bytes of records: it
/// grows past that only as the records turn out to hold more.
fn first_capacity(compressed: u64) -> u64 {
    compressed.saturating_mul(4).saturating_add(4096)
}

/// Exactly `size` bytes decompressed from the zstd frames `records`, or an
/// error. In one call into a buffer of the declared size, not through a
/// stream: a stream copies through its window, and `read_to_end` zeroes the
/// buffer it reads into.
fn zstd_exactly(records: &[u8], size: u64) -> Result<Vec<u8>, String> {
    let size = usize::try_from(size).map_err(|_| format!("zstd: {size} bytes"))?;
    let mut out = Vec::with_capacity(size);
    let got = zstd::bulk::Decompressor::new()
        .and_then(|mut d| d.decompress_to_buffer(records, &mut out))
        .map_err(|e| {
            // The buffer holds exactly the declared size: zstd says too
            // small when the records hold more.
            if e.to_string().contains("too small") {
                format!("zstd: the records decompress to more than {size} bytes, the chunk declares {size}")
            } else {
                format!("zstd: {e}")
            }
        })?;
    if got != size {
        return Err(format!(
            "zstd: the records decompress to {got} bytes, the chunk declares {size}"
        ));
    }
    Ok(out)
}

/// Exactly `size` bytes from `decoder`, or an error.
fn read_bounded(
    decoder: impl Read,
    size: u64,
    compressed: u64,
    name: &str,
) -> Result<Vec<u8>, String> {
    let start = size.min(first_capacity(compressed));
    let mut out = Vec::with_capacity(usize::try_from(start).unwrap_or(0));
    let got = decoder
        .take(size.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| format!("{name}: {e}"))?;
    if got as u64 != size {
        return Err(format!(
            "{name}: the records decompress to {}{got} bytes, the chunk declares {size}",
            if got as u64 > size { "more than " } else { "" }
        ));
    }
    Ok(out)
}

/// A record inside a chunk, of the kinds a chunk holds.
pub(super) enum Inner<'a> {
    Schema(Schema<'a>),
    Channel(Channel<'a>),
    Message(MessageRecord<'a>),
    Other,
}

impl<'a> Inner<'a> {
    pub fn parse(opcode: u8, body: &'a [u8]) -> Result<Self, String> {
        Ok(match opcode {
            op::SCHEMA => Inner::Schema(schema(body)?),
            op::CHANNEL => Inner::Channel(channel(body)?),
            op::MESSAGE => Inner::Message(message(body)?),
            _ => Inner::Other,
        })
    }
}

/// The records of a chunk's content, one after another: opcode and body.
/// A record that does not fit ends the walk with an error.
pub(super) struct Records<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Records<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<(u8, &'a [u8]), String>;

    fn next(&mut self) -> Option<Self::Item> {
        let left = self.bytes.len() - self.at;
        if left == 0 {
            return None;
        }
        let at = self.at;
        // Whatever happens, the walk ends or moves on.
        self.at = self.bytes.len();
        if left < 9 {
            return Some(Err(format!(
                "{left} bytes at byte {at} of the records are no record"
            )));
        }
        let opcode = self.bytes[at];
        let len = u64::from_le_bytes(self.bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        match usize::try_from(len) {
            Ok(len) if len <= left - 9 => {
                self.at = at + 9 + len;
                Some(Ok((opcode, &self.bytes[at + 9..at + 9 + len])))
            }
            _ => Some(Err(format!(
                "the record at byte {at} of the records declares {len} bytes, {} remain",
                left - 9
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_beyond_the_body_are_refused_before_anything_is_allocated() {
        // A schema whose name claims 4 GB.
        let mut body = 7u16.to_le_bytes().to_vec();
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        body.extend_from_slice(b"durian");
        let e = schema(&body).err().unwrap();
        assert!(e.contains("schema name") && e.contains("4294967295"), "{e}");
        // A record inside a chunk that claims more than the chunk holds.
        let mut records = vec![op::MESSAGE];
        records.extend_from_slice(&(u64::MAX - 3).to_le_bytes());
        records.extend_from_slice(&[0; 30]);
        let walked: Vec<_> = Records::new(&records).collect();
        assert_eq!(walked.len(), 1);
        assert!(walked[0].as_ref().is_err_and(|e| e.contains("declares")));
        // A chunk that declares an impossible expansion.
        let c = Chunk {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: 8_400_000_000_000_000_000,
            uncompressed_crc: 0,
            compression: "zstd",
            records: &[0; 16],
        };
        assert!(decompress(&c).is_err());
    }

    #[test]
    fn a_zstd_chunk_decompresses_to_exactly_its_declared_size_or_is_refused() {
        let content: Vec<u8> = (0..5000u32).flat_map(|k| (k * k).to_le_bytes()).collect();
        let packed = zstd::encode_all(&content[..], 3).unwrap();
        let crc = crc32fast::hash(&content);
        let chunk = |declared: usize, crc: u32| Chunk {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: declared as u64,
            uncompressed_crc: crc,
            compression: "zstd",
            records: &packed,
        };
        let n = content.len();
        assert_eq!(decompress(&chunk(n, crc)).unwrap().as_ref(), &content[..]);
        let fewer = decompress(&chunk(n - 1, 0)).err().unwrap();
        assert!(fewer.contains(&format!("more than {}", n - 1)), "{fewer}");
        let more = decompress(&chunk(n + 1, 0)).err().unwrap();
        assert!(more.contains(&format!("decompress to {n} bytes")), "{more}");
        assert!(
            decompress(&chunk(n, crc ^ 1)).is_err(),
            "the CRC is checked"
        );
        // Records cut short are refused, not padded.
        let cut = Chunk {
            records: &packed[..packed.len() / 2],
            ..chunk(n, crc)
        };
        assert!(decompress(&cut).is_err());
        // A declared size beyond the one-call bound goes through the
        // stream, with the same answers.
        let zeros = vec![0u8; 200_000];
        let packed = zstd::encode_all(&zeros[..], 3).unwrap();
        assert!(zeros.len() as u64 > first_capacity(packed.len() as u64));
        let chunk = |declared: usize| Chunk {
            records: &packed,
            ..chunk(declared, 0)
        };
        assert_eq!(
            decompress(&chunk(zeros.len())).unwrap().as_ref(),
            &zeros[..]
        );
        let fewer = decompress(&chunk(zeros.len() - 1)).err().unwrap();
        assert!(fewer.contains("more than"), "{fewer}");
    }
}
