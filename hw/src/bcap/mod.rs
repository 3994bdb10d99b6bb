//! b-CAP, DENSO's binary remote-call protocol: the codec ([`Packet`], [`Variant`]), status
//! codes ([`Hresult`]) and function IDs ([`func`]), and a [`Client`] over UDP or TCP.

pub(crate) mod client;
mod hresult;
mod packet;
mod variant;

pub use client::{BcapError, Client, ClientConfig, Protocol};
pub use hresult::{Hresult, func};
pub use packet::{
    CodecError, EOT, LENGTH_PREFIX, MAX_PACKET, MIN_PACKET, Packet, SOH, frame_length,
};
pub use variant::{Array, MAX_DEPTH, Variant, vt};

/// The largest UDP packet a DENSO controller takes (`UDP_MAX_PACKET`).
pub const UDP_MAX_PACKET: usize = 503;
/// The b-CAP port.
pub const DEFAULT_PORT: u16 = 5007;

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .filter(|t| *t != "|")
            .map(|t| u8::from_str_radix(t, 16).unwrap())
            .collect()
    }

    fn utf16(s: &str) -> String {
        s.encode_utf16()
            .flat_map(u16::to_le_bytes)
            .map(|b| format!("{b:02x} "))
            .collect()
    }

    fn request(serial: u16, id: i32, args: Vec<Variant>) -> Packet {
        Packet {
            serial,
            reserve: 0,
            id,
            args,
        }
    }

    fn check_vector(packet: &Packet, bytes: &[u8]) {
        assert_eq!(packet.encode(), bytes, "encode {packet:?}");
        assert_eq!(&Packet::decode(bytes).unwrap(), packet, "decode");
    }

    #[test]
    fn facts_file_vectors() {
        check_vector(
            &request(1, func::SERVICE_START, vec!["".into()]),
            &hex(
                "01 1e 00 00 00 01 00 00 00 01 00 00 00 01 00 0a 00 00 00 08 00 01 00 00 00 00 00 00 00 04",
            ),
        );
        check_vector(
            &request(1, Hresult::S_OK.0, vec![]),
            &hex("01 10 00 00 00 01 00 00 00 00 00 00 00 00 00 04"),
        );
        check_vector(
            &request(3, Hresult::S_OK.0, vec![Variant::I4(7)]),
            &hex(
                "01 1e 00 00 00 03 00 00 00 00 00 00 00 01 00 0a 00 00 00 03 00 01 00 00 00 07 00 00 00 04",
            ),
        );
        let change_mode = hex(&format!(
            "01 54 00 00 00 05 00 00 00 40 00 00 00 03 00 | 0a 00 00 00 03 00 01 00 00 00 02 00 00 00 | \
             24 00 00 00 08 00 01 00 00 00 1a 00 00 00 {} | 0a 00 00 00 03 00 01 00 00 00 02 01 00 00 | 04",
            utf16("slvChangeMode")
        ));
        assert_eq!(change_mode.len(), 84);
        check_vector(
            &request(
                5,
                func::ROBOT_EXECUTE,
                vec![Variant::I4(2), "slvChangeMode".into(), Variant::I4(0x102)],
            ),
            &change_mode,
        );
        let slv_move = request(
            6,
            func::ROBOT_EXECUTE,
            vec![
                Variant::I4(2),
                "slvMove".into(),
                Variant::Array(Array::R8(vec![10.0, 20.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0])),
            ],
        );
        let bytes = slv_move.encode();
        assert_eq!(bytes.len(), 132);
        // The third argument's header: length 0x46, VT_ARRAY|VT_R8, count 8, then 10.0 as f64.
        let third = 15 + 14 + (4 + 6 + 4 + 14);
        assert_eq!(
            &bytes[third..third + 10],
            &hex("46 00 00 00 05 20 08 00 00 00")[..]
        );
        assert_eq!(&bytes[third + 10..third + 18], &10.0f64.to_le_bytes());
        assert_eq!(&bytes[third + 18..third + 26], &20.0f64.to_le_bytes());
        assert_eq!(&bytes[third + 26..third + 34], &30.0f64.to_le_bytes());
        assert_eq!(Packet::decode(&bytes).unwrap(), slv_move);
    }

    #[test]
    fn every_type_round_trips() {
        let all = vec![
            Variant::Empty,
            Variant::Null,
            Variant::I1(-3),
            Variant::I2(-300),
            Variant::I4(-70000),
            Variant::I8(-1 << 40),
            Variant::Ui1(200),
            Variant::Ui2(60000),
            Variant::Ui4(4_000_000_000),
            Variant::Ui8(1 << 63),
            Variant::R4(1.5),
            Variant::R8(-2.25),
            Variant::Cy(123_4500),
            Variant::Date(45000.5),
            Variant::Error(Hresult::E_FAIL.0),
            Variant::Bool(true),
            Variant::Bool(false),
            Variant::Bstr("Grüße, 世界 🦀".into()),
            Variant::Array(Array::I1(vec![-1, 2])),
            Variant::Array(Array::I2(vec![-1, 2])),
            Variant::Array(Array::I4(vec![1, 0])),
            Variant::Array(Array::I8(vec![i64::MIN])),
            Variant::Array(Array::Ui1(vec![0, 255, 7])),
            Variant::Array(Array::Ui2(vec![65535])),
            Variant::Array(Array::Ui4(vec![7, 8])),
            Variant::Array(Array::Ui8(vec![u64::MAX])),
            Variant::Array(Array::R4(vec![20.0, 10.0, 10.0])),
            Variant::Array(Array::R8(vec![])),
            Variant::Array(Array::Cy(vec![1, 2])),
            Variant::Array(Array::Date(vec![25569.0])),
            Variant::Array(Array::Error(vec![Hresult::E_BUF_FULL.0])),
            Variant::Array(Array::Bool(vec![true, false, true])),
            Variant::Array(Array::Bstr(vec!["".into(), "@MODE".into()])),
            Variant::Array(Array::Variant(vec![
                Variant::I4(1),
                "x".into(),
                Variant::Array(Array::Variant(vec![Variant::R8(0.5), Variant::Empty])),
            ])),
        ];
        let p = request(65535, func::ROBOT_EXECUTE, all);
        let bytes = p.encode();
        assert_eq!(Packet::decode(&bytes).unwrap(), p);
        // BOOL true is −1 on the wire.
        let b = request(1, 0, vec![Variant::Bool(true)]).encode();
        assert_eq!(&b[25..27], &[0xFF, 0xFF]);
    }

    #[test]
    fn malformed_packets_are_typed_errors() {
        let good = request(
            6,
            func::ROBOT_EXECUTE,
            vec![
                Variant::I4(2),
                "slvMove".into(),
                Variant::Array(Array::R8(vec![1.0; 8])),
            ],
        )
        .encode();
        let decode = |b: &[u8]| Packet::decode(b).unwrap_err();

        assert!(matches!(decode(&good[..10]), CodecError::Short { len: 10 }));
        let mut b = good.clone();
        b[0] = 0x02;
        assert!(matches!(decode(&b), CodecError::BadSoh { found: 0x02 }));
        let mut b = good.clone();
        *b.last_mut().unwrap() = 0x05;
        assert!(matches!(decode(&b), CodecError::BadEot { found: 0x05 }));
        // Cut short: the length field no longer matches.
        assert!(matches!(
            decode(&good[..good.len() - 3]),
            CodecError::LengthMismatch {
                declared: 132,
                actual: 129
            }
        ));
        let mut b = good.clone();
        b[1..5].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode(&b), CodecError::BadLength { .. }));
        // An unknown VARIANT type in the first argument (offset 15 + 4).
        let mut b = good.clone();
        b[19] = 0x63;
        assert!(matches!(
            decode(&b),
            CodecError::UnknownType {
                vt: 0x63,
                offset: 19
            }
        ));
        let mut b = good.clone();
        b[19..21].copy_from_slice(&(vt::ARRAY | 0x63).to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::UnknownType { vt: 0x2063, .. }
        ));
        // An argument length running past the end.
        let mut b = good.clone();
        b[15..19].copy_from_slice(&500u32.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::Truncated {
                what: "argument",
                ..
            }
        ));
        // An argument length longer than its VARIANT.
        let arg = |v: Variant, len_delta: i32| {
            let mut b = request(1, 0, vec![v]).encode();
            let len = u32::from_le_bytes(b[15..19].try_into().unwrap()) as i32 + len_delta;
            b[15..19].copy_from_slice(&(len as u32).to_le_bytes());
            if len_delta > 0 {
                b.splice(b.len() - 1..b.len() - 1, vec![0; len_delta as usize]);
            } else {
                b.truncate((b.len() as i32 - 1 + len_delta) as usize);
                b.push(EOT);
            }
            let total = b.len() as u32;
            b[1..5].copy_from_slice(&total.to_le_bytes());
            b
        };
        assert!(matches!(
            decode(&arg(Variant::I4(1), 2)),
            CodecError::ArgLength {
                index: 0,
                declared: 12,
                used: 10
            }
        ));
        assert!(matches!(
            decode(&arg(Variant::I4(1), -1)),
            CodecError::Truncated {
                what: "VARIANT data",
                ..
            }
        ));
        // Array counts that cannot fit, before any allocation.
        let mut b = good.clone();
        let r8 = 15 + 14 + 28 + 4;
        b[r8 + 2..r8 + 6].copy_from_slice(&0x4000_0000u32.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::CountOverflow {
                count: 0x4000_0000,
                ..
            }
        ));
        let mut b = good.clone();
        b[13..15].copy_from_slice(&9000u16.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::CountOverflow {
                count: 9000,
                offset: 13,
                ..
            }
        ));
        // Fewer arguments than argc says.
        let mut b = good.clone();
        b[13..15].copy_from_slice(&4u16.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::Truncated {
                what: "argument length",
                ..
            }
        ));
        // More bytes than argc accounts for.
        let mut b = good.clone();
        b[13..15].copy_from_slice(&2u16.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::TrailingBytes { count: 74 }
        ));
        // A scalar with count 2, a BSTR of odd length, unpaired surrogates.
        let mut b = request(1, 0, vec![Variant::I4(1)]).encode();
        b[21..25].copy_from_slice(&2u32.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::BadScalarCount {
                vt: 3,
                count: 2,
                ..
            }
        ));
        let mut b = request(1, 0, vec!["ab".into()]).encode();
        b[25..29].copy_from_slice(&3u32.to_le_bytes());
        assert!(matches!(
            decode(&b),
            CodecError::OddBstrLength { len: 3, .. }
        ));
        let mut b = request(1, 0, vec!["ab".into()]).encode();
        b[29..31].copy_from_slice(&0xD800u16.to_le_bytes());
        assert!(matches!(decode(&b), CodecError::InvalidUtf16 { .. }));
        // Nesting beyond MAX_DEPTH.
        let mut v = Variant::I4(0);
        for _ in 0..=MAX_DEPTH + 1 {
            v = Variant::Array(Array::Variant(vec![v]));
        }
        assert!(matches!(
            decode(&request(1, 0, vec![v]).encode()),
            CodecError::TooDeep { .. }
        ));
    }

    #[test]
    fn hresults_print_their_names() {
        assert_eq!(Hresult::E_BUF_FULL.to_string(), "E_BUF_FULL (0x83201483)");
        assert_eq!(Hresult(0x1234).to_string(), "HRESULT 0x00001234");
        assert!(Hresult::E_FAIL.is_failure() && !Hresult::S_EXECUTING.is_failure());
    }
}
