//! MCAP bytes taken apart and put together again, for structure-aware
//! mutations: a file is the magic, a list of records and a tail (the end
//! magic, or whatever follows the last record that parses); a chunk's
//! records are the same list inside its (de)compressed body.

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
pub const OP_HEADER: u8 = 0x01;
pub const OP_FOOTER: u8 = 0x02;
pub const OP_SCHEMA: u8 = 0x03;
pub const OP_CHANNEL: u8 = 0x04;
pub const OP_MESSAGE: u8 = 0x05;
pub const OP_CHUNK: u8 = 0x06;
pub const OP_METADATA: u8 = 0x0C;
pub const OP_DATA_END: u8 = 0x0F;

/// One record: its opcode, its body and, if set, a length written in its
/// header instead of the body's.
#[derive(Clone, Debug)]
pub struct Rec {
    pub op: u8,
    pub len: Option<u64>,
    pub body: Vec<u8>,
}

impl Rec {
    pub fn new(op: u8, body: Vec<u8>) -> Self {
        Self {
            op,
            len: None,
            body,
        }
    }
}

/// Records from the start of `bytes` until one does not fit; and the rest.
pub fn parse_records(bytes: &[u8]) -> (Vec<Rec>, Vec<u8>) {
    let mut out = Vec::new();
    let mut at = 0usize;
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        let Some(end) = (len as usize).checked_add(at + 9) else {
            break;
        };
        if len > bytes.len() as u64 || end > bytes.len() {
            break;
        }
        out.push(Rec::new(bytes[at], bytes[at + 9..end].to_vec()));
        at = end;
    }
    (out, bytes[at..].to_vec())
}

pub fn write_records(records: &[Rec], out: &mut Vec<u8>) {
    for r in records {
        out.push(r.op);
        out.extend_from_slice(&r.len.unwrap_or(r.body.len() as u64).to_le_bytes());
        out.extend_from_slice(&r.body);
    }
}

/// A file: magic, records, tail.
#[derive(Clone, Debug)]
pub struct File {
    pub records: Vec<Rec>,
    pub tail: Vec<u8>,
}

impl File {
    /// `None` unless `bytes` starts with the magic.
    pub fn parse(bytes: &[u8]) -> Option<Self> {
        let rest = bytes.strip_prefix(MAGIC)?;
        let (records, tail) = parse_records(rest);
        Some(Self { records, tail })
    }

    pub fn bytes(&self) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        write_records(&self.records, &mut out);
        out.extend_from_slice(&self.tail);
        out
    }

    /// File offsets of the ends of the records (the chunk boundaries among them).
    pub fn record_ends(&self) -> Vec<usize> {
        let mut at = MAGIC.len();
        self.records
            .iter()
            .map(|r| {
                at += 9 + r.body.len();
                at
            })
            .collect()
    }
}

/// A chunk record's body taken apart.
#[derive(Clone, Debug)]
pub struct Chunk {
    pub start: u64,
    pub end: u64,
    pub uncompressed_size: u64,
    pub crc: u32,
    pub compression: String,
    pub data: Vec<u8>,
}

pub fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

pub fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

impl Chunk {
    pub fn parse(body: &[u8]) -> Option<Self> {
        let clen = u32_at(body, 28)? as usize;
        let compression = std::str::from_utf8(body.get(32..32 + clen)?)
            .ok()?
            .to_owned();
        let size = u64_at(body, 32 + clen)? as usize;
        let data = body
            .get(40 + clen..(40 + clen).checked_add(size)?)?
            .to_vec();
        Some(Self {
            start: u64_at(body, 0)?,
            end: u64_at(body, 8)?,
            uncompressed_size: u64_at(body, 16)?,
            crc: u32_at(body, 24)?,
            compression,
            data,
        })
    }

    pub fn body(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&self.start.to_le_bytes());
        b.extend_from_slice(&self.end.to_le_bytes());
        b.extend_from_slice(&self.uncompressed_size.to_le_bytes());
        b.extend_from_slice(&self.crc.to_le_bytes());
        b.extend_from_slice(&(self.compression.len() as u32).to_le_bytes());
        b.extend_from_slice(self.compression.as_bytes());
        b.extend_from_slice(&(self.data.len() as u64).to_le_bytes());
        b.extend_from_slice(&self.data);
        b
    }

    /// The records' bytes, decompressed.
    pub fn content(&self) -> Option<Vec<u8>> {
        use std::io::Read;
        match self.compression.as_str() {
            "" => Some(self.data.clone()),
            "zstd" => zstd::decode_all(&self.data[..]).ok(),
            "lz4" => {
                let mut out = Vec::new();
                lz4::Decoder::new(&self.data[..])
                    .ok()?
                    .read_to_end(&mut out)
                    .ok()?;
                Some(out)
            }
            _ => None,
        }
    }

    /// A chunk of `content` in this chunk's compression; `crc` says whether
    /// the CRC and size are made to match the new content.
    pub fn with_content(&self, content: &[u8], crc: bool) -> Self {
        use std::io::Write;
        let data = match self.compression.as_str() {
            "zstd" => zstd::encode_all(content, 1).unwrap(),
            "lz4" => {
                let mut e = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
                e.write_all(content).unwrap();
                let (data, r) = e.finish();
                r.unwrap();
                data
            }
            _ => content.to_vec(),
        };
        Self {
            uncompressed_size: if crc {
                content.len() as u64
            } else {
                self.uncompressed_size
            },
            crc: if crc {
                crc32fast::hash(content)
            } else {
                self.crc
            },
            data,
            ..self.clone()
        }
    }
}

/// An MCAP string: u32 length, bytes.
pub fn put_str(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u32).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

pub fn schema(id: u16, name: &str, encoding: &str, data: &[u8]) -> Rec {
    let mut b = id.to_le_bytes().to_vec();
    put_str(&mut b, name);
    put_str(&mut b, encoding);
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(data);
    Rec::new(OP_SCHEMA, b)
}

pub fn channel(id: u16, schema_id: u16, topic: &str, encoding: &str) -> Rec {
    let mut b = id.to_le_bytes().to_vec();
    b.extend_from_slice(&schema_id.to_le_bytes());
    put_str(&mut b, topic);
    put_str(&mut b, encoding);
    b.extend_from_slice(&0u32.to_le_bytes());
    Rec::new(OP_CHANNEL, b)
}

pub fn message(channel_id: u16, log_time: u64, data: &[u8]) -> Rec {
    let mut b = channel_id.to_le_bytes().to_vec();
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b.extend_from_slice(data);
    Rec::new(OP_MESSAGE, b)
}

pub fn header() -> Rec {
    let mut b = Vec::new();
    put_str(&mut b, "");
    put_str(&mut b, "fuzz");
    Rec::new(OP_HEADER, b)
}

pub fn chunk(compression: &str, records: &[Rec]) -> Rec {
    let mut content = Vec::new();
    write_records(records, &mut content);
    let empty = Chunk {
        start: 0,
        end: 0,
        uncompressed_size: 0,
        crc: 0,
        compression: compression.into(),
        data: Vec::new(),
    };
    Rec::new(OP_CHUNK, empty.with_content(&content, true).body())
}

/// A whole small file: header, `records`, data end, footer, magic.
pub fn file(records: Vec<Rec>) -> Vec<u8> {
    let mut all = vec![header()];
    all.extend(records);
    all.push(Rec::new(OP_DATA_END, 0u32.to_le_bytes().to_vec()));
    all.push(Rec::new(OP_FOOTER, vec![0; 20]));
    File {
        records: all,
        tail: MAGIC.to_vec(),
    }
    .bytes()
}
