//! The b-CAP codec on the slave-mode hot path: every 8 ms cycle encodes one `slvMove` request
//! and decodes its reply (the joints).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use trepan_hw::bcap::{Array, Packet, Variant, func};

fn bench(c: &mut Criterion) {
    let request = Packet {
        serial: 6,
        reserve: 6,
        id: func::ROBOT_EXECUTE,
        args: vec![
            Variant::I4(2),
            "slvMove".into(),
            Variant::Array(Array::R8(vec![
                0.0, 30.5, 100.25, 0.0, 50.0, 12.5, 0.0, 0.0,
            ])),
        ],
    };
    let reply = Packet {
        serial: 6,
        reserve: 0,
        id: 0,
        args: vec![Variant::Array(Array::R8(vec![
            0.0, 30.5, 100.25, 0.0, 50.0, 12.5, 0.0, 0.0,
        ]))],
    };
    let mut group = c.benchmark_group("bcap/slvMove");
    let mut buf = Vec::with_capacity(256);
    group.bench_function("encode_request", |b| {
        b.iter(|| {
            buf.clear();
            black_box(&request).encode_into(&mut buf);
            black_box(buf.len())
        })
    });
    let request_bytes = request.encode();
    let reply_bytes = reply.encode();
    group.bench_function("decode_request", |b| {
        b.iter(|| Packet::decode(black_box(&request_bytes)).unwrap())
    });
    // The acceptance figure: one cycle's codec work, client and server side together.
    group.bench_function("round_trip", |b| {
        b.iter(|| {
            buf.clear();
            black_box(&request).encode_into(&mut buf);
            let served = Packet::decode(&buf).unwrap();
            let mut out = Vec::with_capacity(96);
            Packet {
                args: reply.args.clone(),
                serial: served.serial,
                ..reply
            }
            .encode_into(&mut out);
            Packet::decode(black_box(&out)).unwrap()
        })
    });
    group.bench_function("decode_reply", |b| {
        b.iter(|| Packet::decode(black_box(&reply_bytes)).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
