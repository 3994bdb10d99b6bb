//! Property tests of the b-CAP codec: random packets round-trip exactly, and no byte string,
//! random or a mutated valid packet, makes the decoder panic.

use proptest::prelude::*;
use trepan_hw::bcap::{Array, Packet, Variant};

fn scalar() -> impl Strategy<Value = Variant> {
    prop_oneof![
        Just(Variant::Empty),
        Just(Variant::Null),
        any::<i8>().prop_map(Variant::I1),
        any::<i16>().prop_map(Variant::I2),
        any::<i32>().prop_map(Variant::I4),
        any::<i64>().prop_map(Variant::I8),
        any::<u8>().prop_map(Variant::Ui1),
        any::<u16>().prop_map(Variant::Ui2),
        any::<u32>().prop_map(Variant::Ui4),
        any::<u64>().prop_map(Variant::Ui8),
        any::<f32>().prop_map(Variant::R4),
        any::<f64>().prop_map(Variant::R8),
        any::<i64>().prop_map(Variant::Cy),
        any::<f64>().prop_map(Variant::Date),
        any::<i32>().prop_map(Variant::Error),
        any::<bool>().prop_map(Variant::Bool),
        ".{0,12}".prop_map(Variant::Bstr),
    ]
}

fn array() -> impl Strategy<Value = Variant> {
    let n = 0..6usize;
    prop_oneof![
        prop::collection::vec(any::<i8>(), n.clone()).prop_map(Array::I1),
        prop::collection::vec(any::<i16>(), n.clone()).prop_map(Array::I2),
        prop::collection::vec(any::<i32>(), n.clone()).prop_map(Array::I4),
        prop::collection::vec(any::<i64>(), n.clone()).prop_map(Array::I8),
        prop::collection::vec(any::<u8>(), n.clone()).prop_map(Array::Ui1),
        prop::collection::vec(any::<u16>(), n.clone()).prop_map(Array::Ui2),
        prop::collection::vec(any::<u32>(), n.clone()).prop_map(Array::Ui4),
        prop::collection::vec(any::<u64>(), n.clone()).prop_map(Array::Ui8),
        prop::collection::vec(any::<f32>(), n.clone()).prop_map(Array::R4),
        prop::collection::vec(any::<f64>(), n.clone()).prop_map(Array::R8),
        prop::collection::vec(any::<i64>(), n.clone()).prop_map(Array::Cy),
        prop::collection::vec(any::<f64>(), n.clone()).prop_map(Array::Date),
        prop::collection::vec(any::<i32>(), n.clone()).prop_map(Array::Error),
        prop::collection::vec(any::<bool>(), n.clone()).prop_map(Array::Bool),
        prop::collection::vec(".{0,6}", n).prop_map(Array::Bstr),
    ]
    .prop_map(Variant::Array)
}

fn variant() -> impl Strategy<Value = Variant> {
    prop_oneof![scalar(), array()].prop_recursive(3, 24, 4, |inner| {
        prop::collection::vec(inner, 0..4).prop_map(|v| Variant::Array(Array::Variant(v)))
    })
}

fn packet() -> impl Strategy<Value = Packet> {
    (
        any::<u16>(),
        any::<u16>(),
        any::<i32>(),
        prop::collection::vec(variant(), 0..5),
    )
        .prop_map(|(serial, reserve, id, args)| Packet {
            serial,
            reserve,
            id,
            args,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    /// Encode → decode → encode gives the same bytes (bytes, not values: NaN ≠ NaN).
    #[test]
    fn packets_round_trip(p in packet()) {
        let bytes = p.encode();
        let decoded = Packet::decode(&bytes).expect("a packet we encoded decodes");
        prop_assert_eq!(decoded.encode(), bytes);
        prop_assert_eq!(decoded.args.len(), p.args.len());
    }

    /// A valid packet with bytes overwritten, cut or extended decodes or fails, never panics.
    #[test]
    fn mutated_packets_never_panic(
        p in packet(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
        fix_length in any::<bool>(),
    ) {
        let mut bytes = p.encode();
        for (at, value) in edits {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        let keep = cut.index(bytes.len() + 1).max(1);
        bytes.truncate(keep);
        if fix_length && bytes.len() >= 5 {
            // Keep SOH and the length right so the decoder goes deep into the arguments.
            bytes[0] = 0x01;
            let n = bytes.len() as u32;
            bytes[1..5].copy_from_slice(&n.to_le_bytes());
            *bytes.last_mut().unwrap() = 0x04;
        }
        let _ = Packet::decode(&bytes);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20000))]

    /// Arbitrary bytes, framed as a packet or not, never panic.
    #[test]
    fn random_bytes_never_panic(mut bytes in prop::collection::vec(any::<u8>(), 0..200), frame in any::<bool>()) {
        if frame && bytes.len() >= 16 {
            bytes[0] = 0x01;
            let n = bytes.len() as u32;
            bytes[1..5].copy_from_slice(&n.to_le_bytes());
            *bytes.last_mut().unwrap() = 0x04;
        }
        let _ = Packet::decode(&bytes);
    }
}

proptest! {
    /// Any datagram is a Net F/T record, a request, or a typed error; none panics, and what
    /// decodes encodes back to the same bytes.
    #[test]
    fn random_bytes_never_panic_the_rdt_codec(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
        use trepan_hw::netft::codec::{Record, Request};
        if let Ok(r) = Record::decode(&bytes) {
            prop_assert_eq!(r.encode().to_vec(), bytes.clone());
        }
        if let Ok(r) = Request::decode(&bytes) {
            prop_assert_eq!(r.encode().to_vec(), bytes);
        }
    }
}
