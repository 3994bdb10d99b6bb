//! ATI Net F/T's Raw Data Transfer (RDT) protocol over UDP: the 8-byte request and the
//! 36-byte record, both big-endian (docs/hardware.md, "Force/torque sensor").
//!
//! Request: `u16` header 0x1234, `u16` command, `u32` sample count (0: until stopped).
//! Record: `u32` rdt_sequence, `u32` ft_sequence, `u32` status, then Fx Fy Fz Tx Ty Tz as
//! `i32` counts; counts per newton and per newton metre come from the sensor's calibration.

/// The request header.
pub const REQUEST_HEADER: u16 = 0x1234;
/// A request's length, bytes.
pub const REQUEST_LEN: usize = 8;
/// A record's length, bytes.
pub const RECORD_LEN: usize = 36;
/// The sensor's RDT port.
pub const RDT_PORT: u16 = 49152;

/// What a request asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Stop streaming.
    Stop,
    /// Start high-speed streaming.
    StartStreaming,
    /// Take the current load as the sensor's bias (the zero of later records).
    SetBias,
}

impl Command {
    /// Its code.
    pub fn code(self) -> u16 {
        match self {
            Command::Stop => 0x0000,
            Command::StartStreaming => 0x0002,
            Command::SetBias => 0x0042,
        }
    }

    /// The command of `code`, if it is one of these.
    pub fn from_code(code: u16) -> Option<Command> {
        match code {
            0x0000 => Some(Command::Stop),
            0x0002 => Some(Command::StartStreaming),
            0x0042 => Some(Command::SetBias),
            _ => None,
        }
    }
}

/// An RDT request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// The command.
    pub command: Command,
    /// Records to stream (0: until stopped).
    pub sample_count: u32,
}

/// Why bytes are not a request or a record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RdtError {
    /// Not the expected length.
    #[error("an RDT {what} is {expected} bytes, got {got}")]
    Length {
        /// Request or record.
        what: &'static str,
        /// Its length.
        expected: usize,
        /// What came.
        got: usize,
    },
    /// A request without the 0x1234 header.
    #[error("an RDT request starts with 0x1234, got {0:#06x}")]
    Header(u16),
    /// A request with a command this client does not speak.
    #[error("unknown RDT command {0:#06x}")]
    Command(u16),
}

/// `bytes` are `expected` long, or the error naming `what`.
fn expect_len(bytes: &[u8], what: &'static str, expected: usize) -> Result<(), RdtError> {
    if bytes.len() == expected {
        Ok(())
    } else {
        Err(RdtError::Length {
            what,
            expected,
            got: bytes.len(),
        })
    }
}

impl Request {
    /// The request's bytes.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut out = [0; REQUEST_LEN];
        out[0..2].copy_from_slice(&REQUEST_HEADER.to_be_bytes());
        out[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        out[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        out
    }

    /// A request from its bytes (what the fake sensor reads).
    pub fn decode(bytes: &[u8]) -> Result<Request, RdtError> {
        expect_len(bytes, "request", REQUEST_LEN)?;
        let header = u16::from_be_bytes([bytes[0], bytes[1]]);
        if header != REQUEST_HEADER {
            return Err(RdtError::Header(header));
        }
        let code = u16::from_be_bytes([bytes[2], bytes[3]]);
        let command = Command::from_code(code).ok_or(RdtError::Command(code))?;
        Ok(Request {
            command,
            sample_count: u32::from_be_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]),
        })
    }
}

/// One RDT record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    /// The record's number in this stream (from 1; wraps).
    pub rdt_sequence: u32,
    /// The sensor's sample number (from power-up; wraps).
    pub ft_sequence: u32,
    /// The sensor's status word: 0 when healthy.
    pub status: u32,
    /// Fx Fy Fz Tx Ty Tz, counts.
    pub counts: [i32; 6],
}

impl Record {
    /// The record's bytes (what the fake sensor sends).
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut out = [0; RECORD_LEN];
        out[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        out[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        out[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (k, c) in self.counts.iter().enumerate() {
            out[12 + 4 * k..16 + 4 * k].copy_from_slice(&c.to_be_bytes());
        }
        out
    }

    /// A record from its bytes.
    pub fn decode(bytes: &[u8]) -> Result<Record, RdtError> {
        expect_len(bytes, "record", RECORD_LEN)?;
        let word = |at: usize| [bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]];
        let mut counts = [0; 6];
        for (k, c) in counts.iter_mut().enumerate() {
            *c = i32::from_be_bytes(word(12 + 4 * k));
        }
        Ok(Record {
            rdt_sequence: u32::from_be_bytes(word(0)),
            ft_sequence: u32::from_be_bytes(word(4)),
            status: u32::from_be_bytes(word(8)),
            counts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_start_request_is_the_documented_eight_bytes() {
        let r = Request {
            command: Command::StartStreaming,
            sample_count: 0,
        };
        assert_eq!(r.encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
        let bias = Request {
            command: Command::SetBias,
            sample_count: 0x01020304,
        };
        assert_eq!(bias.encode(), [0x12, 0x34, 0x00, 0x42, 1, 2, 3, 4]);
        assert_eq!(Request::decode(&bias.encode()), Ok(bias));
    }

    #[test]
    fn a_hand_built_record_decodes_field_by_field() {
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&7u32.to_be_bytes());
        bytes.extend_from_slice(&0xFFFF_FFFEu32.to_be_bytes());
        bytes.extend_from_slice(&0u32.to_be_bytes());
        for c in [1_000_000i32, -2, 3, -1_000_000, 0, i32::MIN] {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
        let r = Record::decode(&bytes).unwrap();
        assert_eq!(r.rdt_sequence, 7);
        assert_eq!(r.ft_sequence, 0xFFFF_FFFE);
        assert_eq!(r.status, 0);
        assert_eq!(r.counts, [1_000_000, -2, 3, -1_000_000, 0, i32::MIN]);
        assert_eq!(r.encode().as_slice(), bytes.as_slice());
    }

    #[test]
    fn every_malformed_case_is_named() {
        assert_eq!(
            Record::decode(&[0; 35]),
            Err(RdtError::Length {
                what: "record",
                expected: 36,
                got: 35
            })
        );
        assert!(matches!(
            Record::decode(&[0; 37]),
            Err(RdtError::Length { got: 37, .. })
        ));
        assert!(matches!(
            Request::decode(&[0x12, 0x34, 0, 2]),
            Err(RdtError::Length { got: 4, .. })
        ));
        assert_eq!(
            Request::decode(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]),
            Err(RdtError::Header(0x4321))
        );
        assert_eq!(
            Request::decode(&[0x12, 0x34, 0, 7, 0, 0, 0, 0]),
            Err(RdtError::Command(7))
        );
        assert_eq!(
            RdtError::Header(0x4321).to_string(),
            "an RDT request starts with 0x1234, got 0x4321"
        );
    }
}
