//! The Net F/T client against the fake sensor on loopback: bias, scaling, and each fault the
//! link can show (drops, reordering, duplicates, a fault status, silence, bytes that are not
//! a record), each typed.

use std::net::UdpSocket;
use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use trepan_core::force::{ForceSample, Wrench};
use trepan_hw::netft::codec::{Command, Request};
use trepan_hw::netft::fake::{FakeNetFt, FakeNetFtConfig, FakeNetFtFaults};
use trepan_hw::netft::{NetFtClient, NetFtConfig, NetFtError};

const COUNTS_PER_N: f64 = 1_000_000.0;
const COUNTS_PER_N_M: f64 = 1_000_000.0;

fn fake(faults: FakeNetFtFaults) -> FakeNetFt {
    FakeNetFt::start(FakeNetFtConfig {
        port: 0,
        faults,
        ..FakeNetFtConfig::default()
    })
    .unwrap()
}

fn config(addr: std::net::SocketAddr, max_lost: u32) -> NetFtConfig {
    NetFtConfig {
        addr,
        counts_per_n: COUNTS_PER_N,
        counts_per_n_m: COUNTS_PER_N_M,
        stale_after: Duration::from_millis(50),
        max_lost,
    }
}

fn clock() -> trepan_core::session::PlatformClock {
    let start = Instant::now();
    Arc::new(move || start.elapsed().as_secs_f64())
}

/// Takes samples for `for_` or until the stream fails.
fn collect(client: &mut NetFtClient, for_: Duration) -> Result<Vec<ForceSample>, NetFtError> {
    let end = Instant::now() + for_;
    let mut all = Vec::new();
    while Instant::now() < end {
        all.extend(client.take()?);
        std::thread::sleep(Duration::from_millis(5));
    }
    all.extend(client.take()?);
    Ok(all)
}

/// Tests that measure time: `scripts/test.sh` runs them in a step of their own, so that the
/// batch tests do not share their two cores.
mod timing {
    use super::*;

    #[test]
    fn the_client_biases_then_streams_the_load_in_si_units() {
        let sensor = fake(FakeNetFtFaults::default());
        // The handpiece's weight at the start is the bias.
        let weight = Wrench::new(Vector3::new(0.0, 0.0, 1.2), Vector3::new(0.01, 0.0, 0.0));
        sensor.set_load(weight);
        std::thread::sleep(Duration::from_millis(5));
        let mut client = NetFtClient::connect(&config(sensor.addr(), 0), clock()).unwrap();
        let before = collect(&mut client, Duration::from_millis(100)).unwrap();
        assert!(
            before.len() > 50,
            "{} records in 100 ms at 1 kHz",
            before.len()
        );
        assert!(before.iter().all(|s| s.wrench.force().norm() < 1e-6));
        let push = Wrench::new(
            Vector3::new(0.02, -0.015, 0.150),
            Vector3::new(-0.0012, 0.0, 0.0031),
        );
        sensor.set_load(weight.plus(&push));
        std::thread::sleep(Duration::from_millis(20));
        let after = collect(&mut client, Duration::from_millis(50)).unwrap();
        let last = after.last().unwrap();
        assert!(
            (last.wrench.force() - push.force()).norm() < 2e-6,
            "{last:?}"
        );
        assert!((last.wrench.torque() - push.torque()).norm() < 2e-6);
        // Stamped in platform time, in order.
        assert!(after.windows(2).all(|w| w[0].time_s <= w[1].time_s));
        let stats = client.stats();
        assert_eq!((stats.lost, stats.out_of_order), (0, 0));
        drop(client);
        std::thread::sleep(Duration::from_millis(10));
        let seen = sensor.stop();
        assert_eq!(
            seen.requests,
            [Command::SetBias, Command::StartStreaming, Command::Stop]
        );
    }

    #[test]
    fn dropped_records_within_the_limit_are_counted_and_beyond_it_are_an_error() {
        let sensor = fake(FakeNetFtFaults {
            drop_every: 10,
            ..FakeNetFtFaults::default()
        });
        let mut client = NetFtClient::connect(&config(sensor.addr(), 3), clock()).unwrap();
        let samples = collect(&mut client, Duration::from_millis(200)).unwrap();
        let stats = client.stats();
        assert!(stats.lost >= 10, "{stats:?}");
        // One in ten missing: lost ≈ records / 9.
        let ratio = stats.lost as f64 / samples.len() as f64;
        assert!((ratio - 1.0 / 9.0).abs() < 0.02, "{stats:?}");
        drop(client);

        let mut strict = NetFtClient::connect(&config(sensor.addr(), 0), clock()).unwrap();
        match collect(&mut strict, Duration::from_millis(200)) {
            Err(NetFtError::Lost {
                missing: 1,
                limit: 0,
                after,
                next,
            }) => assert_eq!(next, after + 2),
            other => panic!("expected lost records, got {other:?}"),
        }
    }

    #[test]
    fn swapped_and_repeated_records_are_dropped_not_taken() {
        let sensor = fake(FakeNetFtFaults {
            swap_every: 7,
            duplicate_every: 5,
            ..FakeNetFtFaults::default()
        });
        let mut client = NetFtClient::connect(&config(sensor.addr(), 1), clock()).unwrap();
        let samples = collect(&mut client, Duration::from_millis(200)).unwrap();
        let stats = client.stats();
        assert!(stats.out_of_order >= 20, "{stats:?}");
        assert_eq!(stats.records, samples.len() as u64);
        // A swapped record is taken once, as lost, then dropped when it comes late.
        assert!(stats.lost > 0, "{stats:?}");
    }

    #[test]
    fn a_fault_status_and_silence_end_the_stream() {
        let sensor = fake(FakeNetFtFaults {
            bad_status_from: Some(40),
            ..FakeNetFtFaults::default()
        });
        let mut client = NetFtClient::connect(&config(sensor.addr(), 0), clock()).unwrap();
        match collect(&mut client, Duration::from_millis(300)) {
            Err(NetFtError::Status {
                status,
                rdt_sequence,
            }) => assert_eq!((status, rdt_sequence), (0x8000_0001, 40)),
            other => panic!("expected a fault status, got {other:?}"),
        }
        // The failure stays: every later call returns it.
        assert!(matches!(client.take(), Err(NetFtError::Status { .. })));

        let quiet = fake(FakeNetFtFaults {
            silent_after: Some(20),
            ..FakeNetFtFaults::default()
        });
        let mut client = NetFtClient::connect(&config(quiet.addr(), 0), clock()).unwrap();
        let t = Instant::now();
        match collect(&mut client, Duration::from_millis(500)) {
            Err(NetFtError::Stale {
                silent_ms,
                limit_ms: 50,
            }) => assert!(silent_ms >= 50, "{silent_ms}"),
            other => panic!("expected a stale stream, got {other:?}"),
        }
        assert!(t.elapsed() < Duration::from_millis(300));
        drop(quiet);

        // A sensor that goes away mid-stream (its socket closed) reads the same.
        let gone = fake(FakeNetFtFaults::default());
        let mut client = NetFtClient::connect(&config(gone.addr(), 0), clock()).unwrap();
        assert!(
            !collect(&mut client, Duration::from_millis(50))
                .unwrap()
                .is_empty()
        );
        drop(gone);
        match collect(&mut client, Duration::from_millis(300)) {
            Err(NetFtError::Stale { .. } | NetFtError::Disconnected(_)) => {}
            other => panic!("expected a dead stream, got {other:?}"),
        }
    }

    #[test]
    fn bytes_that_are_not_a_record_are_named() {
        // A "sensor" that answers the start with 35 bytes.
        let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
        sensor
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut client =
            NetFtClient::connect(&config(sensor.local_addr().unwrap(), 0), clock()).unwrap();
        let mut buf = [0u8; 16];
        let (n, from) = sensor.recv_from(&mut buf).unwrap();
        assert_eq!(
            Request::decode(&buf[..n]).unwrap().command,
            Command::SetBias
        );
        sensor.send_to(&[0u8; 35], from).unwrap();
        match collect(&mut client, Duration::from_millis(100)) {
            Err(NetFtError::Malformed(e)) => {
                assert_eq!(e.to_string(), "an RDT record is 36 bytes, got 35")
            }
            other => panic!("expected a malformed record, got {other:?}"),
        }
    }
}
