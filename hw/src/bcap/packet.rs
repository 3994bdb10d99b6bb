//! b-CAP packets: `SOH | len | serial | reserve | id | argc | args… | EOT`, little-endian
//! (docs/hardware.md, "The protocol as trepan speaks it"). TCP and UDP carry no CRC.

use super::variant::{Reader, Variant};

/// Start of a packet.
pub const SOH: u8 = 0x01;
/// End of a packet.
pub const EOT: u8 = 0x04;
/// SOH, length, serial, reserve, id, argc, EOT.
pub const MIN_PACKET: usize = 16;
/// Bytes up to and including the length field: what a stream reader needs to frame a packet.
pub const LENGTH_PREFIX: usize = 5;
/// Packets longer than this are refused (a controller's largest, a file transfer, is far
/// smaller); it bounds what a corrupt length field can make a reader allocate.
pub const MAX_PACKET: usize = 16 << 20;

/// Why bytes are not a b-CAP packet.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// Fewer bytes than the smallest packet.
    #[error("packet of {len} bytes is shorter than the minimum {MIN_PACKET}")]
    Short {
        /// Bytes received.
        len: usize,
    },
    /// The first byte is not SOH.
    #[error("packet starts with 0x{found:02x}, not SOH 0x01")]
    BadSoh {
        /// The byte found.
        found: u8,
    },
    /// The last byte is not EOT.
    #[error("packet ends with 0x{found:02x}, not EOT 0x04")]
    BadEot {
        /// The byte found.
        found: u8,
    },
    /// The length field disagrees with the bytes received.
    #[error("length field says {declared} bytes, the packet has {actual}")]
    LengthMismatch {
        /// The length field.
        declared: u64,
        /// Bytes received.
        actual: usize,
    },
    /// The length field is beyond [`MAX_PACKET`] (or below [`MIN_PACKET`]).
    #[error("length field {declared} is outside {MIN_PACKET}..={MAX_PACKET}")]
    BadLength {
        /// The length field.
        declared: u64,
    },
    /// A VARIANT type code this codec does not know.
    #[error("unknown VARIANT type 0x{vt:04x} at byte {offset}")]
    UnknownType {
        /// The code.
        vt: u16,
        /// Where the VARIANT starts.
        offset: usize,
    },
    /// The packet ends inside a field.
    #[error("truncated {what} at byte {offset}: needs {needed} bytes, {available} left")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Where it starts.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// An element or argument count that cannot fit in the bytes left.
    #[error("count {count} at byte {offset} cannot fit in the {available} bytes left")]
    CountOverflow {
        /// The count.
        count: u32,
        /// Where the count's VARIANT (or argc) starts.
        offset: usize,
        /// Bytes left.
        available: usize,
    },
    /// A scalar VARIANT whose count is not 1.
    #[error("scalar VARIANT type {vt} at byte {offset} has count {count}, not 1")]
    BadScalarCount {
        /// The type code.
        vt: u16,
        /// Its count.
        count: u32,
        /// Where it starts.
        offset: usize,
    },
    /// An argument whose VARIANT does not fill its length field exactly.
    #[error("argument {index} declares {declared} bytes but its VARIANT takes {used}")]
    ArgLength {
        /// Argument index, from 0.
        index: usize,
        /// Its length field.
        declared: u32,
        /// Bytes its VARIANT used.
        used: usize,
    },
    /// A BSTR with an odd byte length.
    #[error("BSTR at byte {offset} has an odd byte length {len}")]
    OddBstrLength {
        /// The length.
        len: u32,
        /// Where it starts.
        offset: usize,
    },
    /// A BSTR that is not valid UTF-16.
    #[error("BSTR at byte {offset} is not valid UTF-16")]
    InvalidUtf16 {
        /// Where it starts.
        offset: usize,
    },
    /// VARIANT arrays nested too deep.
    #[error(
        "VARIANT arrays nested deeper than {} at byte {offset}",
        super::variant::MAX_DEPTH
    )]
    TooDeep {
        /// Where the too-deep VARIANT starts.
        offset: usize,
    },
    /// Bytes between the last argument and EOT.
    #[error("{count} bytes after the last argument")]
    TrailingBytes {
        /// How many.
        count: usize,
    },
}

/// One request or reply.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// Request counter 1..=65535 (the reply echoes it).
    pub serial: u16,
    /// TCP: 0. UDP: the serial of the first attempt of this call (retry identification).
    pub reserve: u16,
    /// A function ID (request) or an HRESULT (reply).
    pub id: i32,
    /// Arguments (request) or the return value, 0 or 1 of them (reply).
    pub args: Vec<Variant>,
}

impl Packet {
    /// The encoded packet.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64);
        self.encode_into(&mut out);
        out
    }

    /// Appends the encoded packet to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let start = out.len();
        out.push(SOH);
        out.extend_from_slice(&[0; 4]);
        out.extend_from_slice(&self.serial.to_le_bytes());
        out.extend_from_slice(&self.reserve.to_le_bytes());
        out.extend_from_slice(&self.id.to_le_bytes());
        out.extend_from_slice(&(self.args.len() as u16).to_le_bytes());
        for arg in &self.args {
            let len_at = out.len();
            out.extend_from_slice(&[0; 4]);
            arg.encode_into(out);
            let len = (out.len() - len_at - 4) as u32;
            out[len_at..len_at + 4].copy_from_slice(&len.to_le_bytes());
        }
        out.push(EOT);
        let total = (out.len() - start) as u32;
        out[start + 1..start + 5].copy_from_slice(&total.to_le_bytes());
    }

    /// Decodes exactly one packet; any defect is a [`CodecError`] (never a panic).
    pub fn decode(bytes: &[u8]) -> Result<Packet, CodecError> {
        if bytes.len() < MIN_PACKET {
            return Err(CodecError::Short { len: bytes.len() });
        }
        if bytes[0] != SOH {
            return Err(CodecError::BadSoh { found: bytes[0] });
        }
        let declared = frame_length(bytes)?;
        if declared != bytes.len() {
            return Err(CodecError::LengthMismatch {
                declared: declared as u64,
                actual: bytes.len(),
            });
        }
        let last = bytes[bytes.len() - 1];
        if last != EOT {
            return Err(CodecError::BadEot { found: last });
        }
        let mut r = Reader::new(&bytes[..bytes.len() - 1], 0);
        r.take(LENGTH_PREFIX, "header")?;
        let serial = r.u16("serial")?;
        let reserve = r.u16("reserve")?;
        let id = i32::from_le_bytes(r.array("id")?);
        let argc_at = r.offset();
        let argc = r.u16("argc")?;
        if argc as usize * 4 > r.remaining() {
            return Err(CodecError::CountOverflow {
                count: argc.into(),
                offset: argc_at,
                available: r.remaining(),
            });
        }
        let mut args = Vec::with_capacity(argc.into());
        for index in 0..argc as usize {
            let declared = r.u32("argument length")?;
            let at = r.offset();
            let body = r.take(declared as usize, "argument")?;
            let mut inner = Reader::new(body, at);
            args.push(Variant::decode(&mut inner, 0)?);
            if inner.remaining() != 0 {
                return Err(CodecError::ArgLength {
                    index,
                    declared,
                    used: declared as usize - inner.remaining(),
                });
            }
        }
        if r.remaining() != 0 {
            return Err(CodecError::TrailingBytes {
                count: r.remaining(),
            });
        }
        Ok(Packet {
            serial,
            reserve,
            id,
            args,
        })
    }
}

/// The total length a packet's first [`LENGTH_PREFIX`] bytes announce (for framing a stream),
/// checked against [`MIN_PACKET`]..=[`MAX_PACKET`].
pub fn frame_length(prefix: &[u8]) -> Result<usize, CodecError> {
    if prefix.len() < LENGTH_PREFIX {
        return Err(CodecError::Short { len: prefix.len() });
    }
    if prefix[0] != SOH {
        return Err(CodecError::BadSoh { found: prefix[0] });
    }
    let declared = u32::from_le_bytes(prefix[1..5].try_into().expect("4 bytes"));
    let n = declared as usize;
    if !(MIN_PACKET..=MAX_PACKET).contains(&n) {
        return Err(CodecError::BadLength {
            declared: declared.into(),
        });
    }
    Ok(n)
}
